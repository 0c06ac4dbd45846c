"""The ``--set key=value`` override language of scenarios.

A key is a dotted TOML path (``plant.modes[2].A``, tables of an array numbered from 1);
the value is typed by the kind :data:`~orchestrator.scenario_schema.SCHEMA` gives that key
(TOML syntax, bare strings accepted for string keys). :func:`parse_override` reads one item,
:func:`apply_overrides` applies many to a parsed scenario, reporting every bad one at once.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

from orchestrator.scenario_schema import SCHEMA, suggest
from swdelay.errors import ConfigurationError
from swdelay.validation import Problems

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _schema_at(key: str) -> tuple[list[tuple[str, int | None]], Any]:
    """Split ``plant.modes[2].A`` into parts and return the schema kind at that key."""
    node: Any = SCHEMA
    parts: list[tuple[str, int | None]] = []
    done = ""
    for piece in key.split("."):
        match = _PART.match(piece)
        if not match or not isinstance(node, dict):
            raise ConfigurationError(f"--set {key}: cannot parse the key at {piece!r}")
        name, index = match.group(1), match.group(2)
        if name not in node:
            raise ConfigurationError(f"--set {key}: unknown key "
                                     f"{(done + '.' if done else '') + name!r}"
                                     f"{suggest(name, node, done)}")
        node = node[name]
        if isinstance(node, tuple):
            if index is None:
                raise ConfigurationError(f"--set {key}: {name} is an array of tables; "
                                         f"write {name}[i].KEY (i from 1)")
            node = node[0]
        elif index is not None:
            raise ConfigurationError(f"--set {key}: {name} is not an array of tables")
        parts.append((name, None if index is None else int(index)))
        done = f"{done}.{piece}" if done else piece
    if isinstance(node, dict):
        raise ConfigurationError(f"--set {key}: is a table; set one of its keys "
                                 f"({', '.join(node)})")
    return parts, node


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``key=value`` and type the value by the schema (TOML syntax, bare strings ok).

    Examples
    --------
    >>> parse_override("controller.use_dwell_time=false")
    ('controller.use_dwell_time', False)
    >>> parse_override("simulation.integrator=euler")
    ('simulation.integrator', 'euler')
    """
    if "=" not in item:
        raise ConfigurationError(f"--set {item!r}: expected key=value")
    key, text = (s.strip() for s in item.split("=", 1))
    _, kind = _schema_at(key)
    return key, _typed(key, text, kind)


def _typed(key: str, text: str, kind: str) -> Any:
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = _NOT_TOML
    if kind == "str":
        return value if isinstance(value, str) else text
    if kind == "norm":
        return text if value is _NOT_TOML else value
    if kind == "bool":
        lowered = text.lower()
        if lowered in ("true", "false"):
            return lowered == "true"
        raise ConfigurationError(f"--set {key}: expected true or false, got {text!r}")
    if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind == "number" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return value
    if kind == "array" and isinstance(value, (list, int, float)) and not isinstance(value, bool):
        return value
    want = {"int": "an integer", "number": "a number", "array": "an array like [1, 2]"}[kind]
    raise ConfigurationError(f"--set {key}: expected {want}, got {text!r}")


_NOT_TOML = object()


def apply_overrides(raw: Mapping[str, Any], overrides: Iterable[str] | Mapping[str, Any]
                    ) -> dict[str, Any]:
    """Return a deep copy of ``raw`` with each override applied.

    ``overrides`` is an iterable of ``"key=value"`` strings (typed by :data:`SCHEMA`) or a
    mapping from dotted keys to values. Unknown keys and wrongly typed values raise
    ConfigurationError (all of them, together).
    """
    out = _deepcopy(raw)
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    problems = Problems()
    for item in items:
        try:
            key, value = parse_override(item) if isinstance(item, str) else item
            parts, _ = _schema_at(key)
            _assign(out, parts, value, key)
        except ConfigurationError as exc:
            for msg in exc.problems:
                problems.add(msg)
    problems.raise_if_any()
    return out


def _assign(raw: dict, parts, value, key: str) -> None:
    node = raw
    for i, (name, index) in enumerate(parts):
        last = i == len(parts) - 1
        if index is None:
            if last:
                node[name] = value
                return
            node = node.setdefault(name, {})
            continue
        tables = node.setdefault(name, [])
        if not 1 <= index <= len(tables) + 1:
            raise ConfigurationError(f"--set {key}: {name} has {len(tables)} tables; "
                                     f"index {index} is out of range (1-based)")
        if index == len(tables) + 1:
            tables.append({})
        node = tables[index - 1]


def _deepcopy(obj):
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deepcopy(v) for v in obj]
    return obj
