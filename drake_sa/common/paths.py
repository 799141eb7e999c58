"""Where drake-sa's robot and scene models and its scenario files are.

An installed wheel carries them as package data (``drake_sa/models``, ``drake_sa/diagrams``);
in a checkout (and its editable install) they are the top-level ``models/`` and ``diagrams/``.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def _data_dir(name: str) -> Path:
    packaged = Path(str(importlib.resources.files("drake_sa") / name))
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / name


#: The ``drake_sa_models`` package (``package.xml``): the JACO, the table, objects and markers.
MODELS_DIR = _data_dir("models")
#: The scenario files and the rendered system graphs.
DIAGRAMS_DIR = _data_dir("diagrams")
DEFAULT_SCENARIO = DIAGRAMS_DIR / "default.yaml"

__all__ = ["MODELS_DIR", "DIAGRAMS_DIR", "DEFAULT_SCENARIO"]
