"""The base of drake-sa's enumerations of modes (conditions, policies, filters, ...).

Scenario files and command lines spell modes as strings; each mode is one enumeration whose
:meth:`Mode.parse` is the one place a spelling is checked. Members are strings too, so they
compare equal to, print as and serialise to their spelling.
"""

from __future__ import annotations

import enum


class Mode(str, enum.Enum):
    """A string enumeration: ``Mode.parse("x")`` or an error listing the known spellings."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The known spellings, in declaration order."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, text: str | Mode, field: str = "") -> Mode:
        """The member spelled ``text``; a ValueError naming ``field`` (when given) and the known
        spellings otherwise."""
        try:
            return cls(text)
        except ValueError:
            where = f"{field}: " if field else ""
            raise ValueError(f"{where}'{text}' is not one of {', '.join(cls.names())}") from None


__all__ = ["Mode"]
