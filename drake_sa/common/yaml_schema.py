"""Checks a YAML document against a typed schema before Drake loads it, and numbers against ranges.

Drake's ``yaml_load_typed`` rejects unknown keys and bad values, but its messages name neither
the file, the line nor the full key path. This walker reports those, for the dataclasses of
:mod:`drake_sa.sim.scenario` and the Drake config structs (which describe themselves in
``__fields__``), so a user sees ``scenario.yaml:12: controller.gain: ...`` and not a traceback.
It also rejects a key given twice (YAML would silently keep the last) and returns a
:class:`YamlIndex` (each key's line, and which values are .inf or .nan), so the range checks
after loading (:class:`Range`, used by the scenario and the command line alike) can name the
line too. Pure: no Drake.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from pathlib import Path

import yaml

from drake_sa.errors import ScenarioError


def _fields(schema: type) -> dict[str, typing.Any] | None:
    """The named fields of a dataclass or a Drake config struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints.get(f.name, f.type) for f in dataclasses.fields(schema)}
    declared = getattr(schema, "__fields__", None)
    if isinstance(declared, tuple):
        return {f.name: f.type for f in declared}
    return None


#: A YAML 1.2 float such as ``1e-3``, which PyYAML (YAML 1.1) reads as a string but Drake's
#: loader (yaml-cpp) reads as a number.
_YAML12_FLOAT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")


def _where(source: str, node: yaml.Node) -> str:
    return f"{source}:{node.start_mark.line + 1}"


def _check_scalar(node: yaml.Node, schema: type, key: str, source: str) -> None:
    if not isinstance(node, yaml.ScalarNode):
        raise ScenarioError(f"{_where(source, node)}: {key}: expected a {schema.__name__}, "
                            f"got a {'list' if isinstance(node, yaml.SequenceNode) else 'mapping'}")
    value = yaml.safe_load(node.value) if node.style is None else node.value
    if schema is float and node.style is None and _YAML12_FLOAT.fullmatch(node.value):
        value = float(node.value)
    ok = {
        bool: isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        float: isinstance(value, (int, float)) and not isinstance(value, bool),
        str: True,
    }[schema]
    if not ok:
        raise ScenarioError(f"{_where(source, node)}: {key}: expected a {schema.__name__}, "
                            f"got {node.value!r}")
    if schema is float and _ANGLE_KEY.search(key):
        _check_angle(node, key, source)


#: Angles in degrees (a rotation's rpy ``deg``, an axis-angle's ``angle_deg``) as the last part
#: of a key: beyond a few turns a number is a typo, and at 1e300 the angle is meaningless.
_ANGLE_KEY = re.compile(r"(^|\.)(deg|angle_deg)(\[\d+\])?$")


def _vector_size(options: typing.Sequence[typing.Any]) -> int | None:
    """The length Drake's ``DeterministicVector<N>`` among ``options`` fixes, if any."""
    for option in options:
        found = re.search(r"Vector\D*(\d+)", getattr(option, "__name__", ""))
        if found:
            return int(found.group(1))
    return None


def _check_vector(node: yaml.Node, size: int | None, key: str, source: str) -> None:
    if not isinstance(node, yaml.SequenceNode):
        raise ScenarioError(f"{_where(source, node)}: {key}: expected a list of numbers")
    if size is not None and len(node.value) != size:
        raise ScenarioError(f"{_where(source, node)}: {key}: needs {size} numbers, got "
                            f"{len(node.value)}")
    for i, item in enumerate(node.value):
        _check_scalar(item, float, f"{key}[{i}]", source)


def _check_angle(node: yaml.ScalarNode, key: str, source: str) -> None:
    value = float(yaml.safe_load(node.value)) if node.style is None else math.nan
    problem = ANGLE_RANGE.problem(value) if math.isfinite(value) else None  # .nan: later
    if problem:
        raise ScenarioError(f"{_where(source, node)}: {key}: {problem}")


def check_node(node: yaml.Node, schema: typing.Any, key: str, source: str) -> None:
    """Raises ScenarioError at the first key or value of ``node`` that ``schema`` rejects."""
    import numpy as np  # here, not at the top: the command line imports Range from this module

    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    if schema in (bool, int, float, str):
        _check_scalar(node, schema, key, source)
    elif origin is typing.Union:
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            check_node(node, options[0], key, source)
        else:
            # A variant: YAML selects the alternative by tag (e.g. !Rpy); check that one.
            tag = node.tag.lstrip("!") if node.tag.startswith("!") else None
            chosen = [a for a in options if tag and getattr(a, "__name__", "") == tag]
            if chosen:
                check_node(node, chosen[0], key, source)
            elif tag is None and np.ndarray in options:
                # Untagged, Drake's vector-or-distribution (a translation, rpy angles) is a
                # plain list: Drake's own message for another length or a scalar is pybind's,
                # with no key or line.
                _check_vector(node, _vector_size(options), key, source)
            elif tag is None and float in options:
                _check_scalar(node, float, key, source)  # a number-or-distribution, untagged
    elif origin in (list, typing.List, tuple) or (origin is not None
                                                 and origin.__name__ == "Sequence"):
        if not isinstance(node, yaml.SequenceNode):
            raise ScenarioError(f"{_where(source, node)}: {key}: expected a list")
        for i, item in enumerate(node.value):
            check_node(item, args[0] if args else typing.Any, f"{key}[{i}]", source)
    elif origin in (dict, typing.Dict) or (origin is not None and origin.__name__ == "Mapping"):
        if not isinstance(node, yaml.MappingNode):
            raise ScenarioError(f"{_where(source, node)}: {key}: expected a mapping")
        for k, v in node.value:
            check_node(v, args[1] if args else typing.Any, f"{key}.{k.value}", source)
    elif schema is np.ndarray:
        _check_vector(node, None, key, source)
    else:
        fields = _fields(schema) if isinstance(schema, type) else None
        if fields is None:
            return  # A type we do not model; Drake's loader still checks it.
        if not isinstance(node, yaml.MappingNode):
            raise ScenarioError(f"{_where(source, node)}: {key or 'scenario'}: expected a mapping")
        for k, v in node.value:
            name = k.value
            full = f"{key}.{name}" if key else name
            if name not in fields:
                known = ", ".join(sorted(fields))
                raise ScenarioError(f"{_where(source, k)}: unknown key '{full}' (known: {known})")
            check_node(v, fields[name], full, source)


@dataclasses.dataclass
class YamlIndex:
    """Where each key of a document is, and which of its numbers are not finite."""

    #: Full key path (``controller.control_period``, ``robot.kp[3]``) → 1-based line.
    lines: dict[str, int] = dataclasses.field(default_factory=dict)
    #: Key paths whose value is a YAML .inf, -.inf or .nan.
    non_finite: list[str] = dataclasses.field(default_factory=list)


def _is_non_finite(node: yaml.ScalarNode) -> bool:
    if node.style is not None:  # quoted: a string, whatever it spells
        return False
    if _YAML12_FLOAT.fullmatch(node.value):  # 1e999, which Drake reads as inf
        return not math.isfinite(float(node.value))
    value = yaml.safe_load(node.value)  # .inf, -.inf, .nan
    return isinstance(value, float) and not math.isfinite(value)


def index_node(node: yaml.Node, key: str, source: str, index: YamlIndex) -> None:
    """Records every key's line in ``index``; raises ScenarioError at a key given twice.

    Schema-free, so it also covers the parts :func:`check_node` leaves to Drake.
    """
    if isinstance(node, yaml.MappingNode):
        first_line: dict[str, int] = {}
        for k, v in node.value:
            name = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            full = f"{key}.{name}" if key else name
            line = k.start_mark.line + 1
            if name in first_line:
                # YAML keeps the last silently; a repeated key is almost always an edit gone wrong.
                raise ScenarioError(f"{source}:{line}: {full}: duplicate key (also on line "
                                    f"{first_line[name]}; YAML would keep only the last)")
            first_line[name] = line
            index.lines[full] = line
            index_node(v, full, source, index)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            index.lines[f"{key}[{i}]"] = item.start_mark.line + 1
            index_node(item, f"{key}[{i}]", source, index)
    elif isinstance(node, yaml.ScalarNode) and _is_non_finite(node):
        index.non_finite.append(key)


#: The deepest nesting a document may have. The scenario's deepest values (the numbers of
#: directives[].add_model.default_free_body_pose.body.rotation.deg) are 9 levels down; the
#: walkers here and PyYAML's composer recurse once per level, and 1,000 levels overflowed
#: Python's stack.
MAX_DEPTH = 64
#: The most values a document may hold with its aliases expanded (``*a`` repeats the ``&a``
#: value wherever it appears). The shipped scenarios hold about 200; nine levels of
#: ``&a [*a, ...]`` expand to 9^9, which the walkers (and Drake's loader) would visit one by one.
MAX_VALUES = 100_000


class _TooDeep(Exception):
    """Raised by :class:`_BoundedLoader` at the first node nested deeper than MAX_DEPTH."""

    def __init__(self, line: int) -> None:
        super().__init__(line)
        self.line = line


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a nesting bound: its composer recurses once per level."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):  # noqa: ANN001 (PyYAML's signature)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _TooDeep(self.peek_event().start_mark.line + 1)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _compose(text: str, source: str | Path) -> yaml.Node | None:
    """The document's node graph (aliases shared, not expanded), nesting at most MAX_DEPTH."""
    loader = None
    try:
        loader = _BoundedLoader(text)   # PyYAML's reader refuses control characters here
        return loader.get_single_node()
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{source}{line}: YAML syntax error: {e.problem}") from None
    except yaml.reader.ReaderError as e:
        line = text[:e.position].count("\n") + 1
        raise ScenarioError(f"{source}:{line}: YAML syntax error: the character "
                            f"U+{e.character:04X} is not allowed in YAML") from None
    except _TooDeep as e:
        raise ScenarioError(f"{source}:{e.line}: nested more than {MAX_DEPTH} levels deep (a "
                            "scenario nests 9)") from None
    finally:
        if loader is not None:
            loader.dispose()


def check_expansion(root: yaml.Node, source: str | Path) -> None:
    """Raises ScenarioError if ``root`` with its aliases expanded nests deeper than MAX_DEPTH
    (an alias inside its own anchor is a cycle, infinitely deep) or holds more than MAX_VALUES
    values. Iterative, and stops at the bound, so a bomb costs at most MAX_VALUES steps."""
    stack = [(root, 1)]
    count = 0
    while stack:
        node, depth = stack.pop()
        count += 1
        if depth > MAX_DEPTH:
            raise ScenarioError(f"{_where(source, node)}: nested more than {MAX_DEPTH} levels "
                                "deep once its aliases are expanded (an alias inside its own "
                                "anchor never ends)")
        if count > MAX_VALUES:
            raise ScenarioError(f"{_where(source, node)}: more than {MAX_VALUES:,} values once "
                                "its aliases are expanded (a scenario holds about 200; "
                                "each *alias repeats its &anchor's value)")
        if isinstance(node, yaml.MappingNode):
            stack.extend((child, depth + 1) for pair in node.value for child in pair)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((child, depth + 1) for child in node.value)


def check_yaml(text: str, schema: type, source: str | Path) -> YamlIndex:
    """Parses ``text`` and checks it against ``schema``; raises ScenarioError naming ``source``.

    Returns where each key is, for the checks that run after loading.
    """
    root = _compose(text, source)
    if root is None:
        raise ScenarioError(f"{source}: the file is empty")
    check_expansion(root, source)
    index = YamlIndex()
    index_node(root, "", str(source), index)
    check_node(root, schema, "", str(source))
    return index


# --- Ranges -----------------------------------------------------------------------------------

def _number(x: float) -> str:
    """A bound as a person writes it: 0.5, 1e-04, 3600, π, inf."""
    if x == math.pi:
        return "π"
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return f"{x:g}"


@dataclasses.dataclass(frozen=True)
class Range:
    """An interval a number must lie in, its unit and why (all three go into the message).

    Closed ends by default; an open end is written ( or ). NaN is outside every range, and an
    infinite value is inside only at a closed infinite end (``Range(0, math.inf)`` is [0, inf]).
    """

    lo: float
    hi: float
    unit: str = ""
    why: str = ""
    lo_open: bool = False
    hi_open: bool = False
    #: Only whole numbers (a count, a seed, a pixel size).
    integer: bool = False

    def __str__(self) -> str:
        interval = (f"{'(' if self.lo_open else '['}{_number(self.lo)}, "
                    f"{_number(self.hi)}{')' if self.hi_open else ']'}")
        return f"{interval} {self.unit}" if self.unit else interval

    def contains(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        whole = not self.integer or (isinstance(value, int) and not isinstance(value, bool))
        return bool(above and below and whole)  # False for NaN: it compares False with all

    def problem(self, value: float) -> str | None:
        """None if ``value`` is in range, else the message: what the range is, why, and got what."""
        if self.contains(value):
            return None
        why = f" ({self.why})" if self.why else ""
        kind = "an integer" if self.integer else ""
        return f"must be {kind + ' ' if kind else ''}in {self}{why}, got {value!r}"


#: The range of an angle in degrees in the directives (see _ANGLE_KEY).
ANGLE_RANGE = Range(-360.0, 360.0, "deg", "a full turn either way")
