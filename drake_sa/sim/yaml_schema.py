"""Checks a YAML document against a typed schema before Drake loads it.

Drake's ``yaml_load_typed`` rejects unknown keys and bad values, but its messages name neither
the file, the line nor the full key path. This walker reports those, for the dataclasses of
:mod:`drake_sa.sim.scenario` and the Drake config structs (which describe themselves in
``__fields__``), so a user sees ``scenario.yaml:12: controller.gain: ...`` and not a traceback.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import numpy as np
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


def check_node(node: yaml.Node, schema: typing.Any, key: str, source: str) -> None:
    """Raises ScenarioError at the first key or value of ``node`` that ``schema`` rejects."""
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
        if not isinstance(node, yaml.SequenceNode):
            raise ScenarioError(f"{_where(source, node)}: {key}: expected a list of numbers")
        for i, item in enumerate(node.value):
            _check_scalar(item, float, f"{key}[{i}]", source)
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


def check_yaml(text: str, schema: type, source: str | Path) -> None:
    """Parses ``text`` and checks it against ``schema``; raises ScenarioError naming ``source``."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{source}{line}: YAML syntax error: {e.problem}") from None
    if root is None:
        raise ScenarioError(f"{source}: the file is empty")
    check_node(root, schema, "", str(source))
