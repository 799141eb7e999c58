"""Where the commands write their results."""

from __future__ import annotations

import datetime
from pathlib import Path


def default_out_dir(name: str) -> Path:
    """A new folder under ``runs/`` named by the time and ``name``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{name}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out
