"""The lift experiment's configuration as a TOML file: ``npimitate lift --print-config`` writes
one, ``npimitate lift --config FILE`` reads one.

Every field of ``LiftExperimentConfig`` is a top-level key; the planner's settings are the
``[planner]`` table (``PlannerConfig``), the robot's servos the ``[servo]`` table
(``ServoProfile``) and the retargeting rules the ``[retargeting]`` table. TOML has no null: a
setting that is switched off is written ``"none"``, and a setting left out of a file keeps the
value of the configuration the file is read over (the defaults, or ``--quick``'s).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path

from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.inference.planner_config import PlannerConfig
from npimitate.sim.robot import ServoProfile

NONE = "none"
_TABLES = {"planner": PlannerConfig, "servo": ServoProfile}


def _value(value) -> str:
    if value is None:
        return f'"{NONE}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"a configuration value must be finite, got {value!r}")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def config_to_toml(config: LiftExperimentConfig) -> str:
    """The whole configuration as TOML text (every setting, the defaults included)."""
    lines = ["# npimitate lift configuration (npimitate lift --config FILE)"]
    tables = []
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if field.name in _TABLES:
            body = [
                f"{f.name} = {_value(getattr(value, f.name))}" for f in dataclasses.fields(value)
            ]
            tables.append((field.name, body))
        elif field.name == "retargeting":
            tables.append((field.name, [f"{k} = {_value(v)}" for k, v in value.items()]))
        else:
            lines.append(f"{field.name} = {_value(value)}")
    for name, body in tables:
        lines += ["", f"[{name}]", *body]
    return "\n".join(lines) + "\n"


def _convert(where: str, value, hint):
    """``value`` as read from TOML, as the annotation ``hint`` types it (``int``, ``float``,
    ``bool``, ``str``, ``tuple[X, ...]``, ``tuple[X, Y]``, a union, ``X | None``), or a
    ``ValueError`` naming ``where``. Ranges are the configuration's own checks."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (types.UnionType, typing.Union):
        if type(None) in args and value == NONE:
            return None
        arms = [a for a in args if a is not type(None)]
        for arm in arms:
            try:
                return _convert(where, value, arm)
            except ValueError:
                continue
        wanted = " or ".join(_NAMES.get(a, str(a)) for a in arms)
        raise ValueError(
            f"{where}: expected {wanted}" + (f" or {NONE!r}" if type(None) in args else "")
            + f", got {value!r}"
        )  # fmt: skip
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, list):
            raise ValueError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(f"{where}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where}: expected a list of {len(args)}, got {value!r}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_convert(f"{where}[{i}]", v, a) for i, (v, a) in pairs)
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"{where}: no TOML reading for a setting of type {hint}")


_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def _fields(cls, table: dict, owner: str) -> dict:
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - fields)
    if unknown:
        raise ValueError(f"{owner}{unknown[0]}: not a setting (expected one of {sorted(fields)})")
    hints = typing.get_type_hints(cls)
    return {name: _convert(f"{owner}{name}", value, hints[name]) for name, value in table.items()}


RETARGETING_HINTS = {"balance_limit": float | None, "speed_limit": float | None,
                     "lean_axis": bool}  # fmt: skip
"""The ``[retargeting]`` table's keys (``npimitate.experiment.teacher.load_teacher`` options) and
types."""


def config_from_toml(text: str, base: LiftExperimentConfig | None = None,
                     source: str = "configuration") -> LiftExperimentConfig:  # fmt: skip
    """The configuration that ``text`` sets over ``base`` (default ``LiftExperimentConfig()``).

    Raises:
        ValueError: not TOML, an unknown key, or a value of the wrong type or range (the message
            names ``source`` and the key).
    """
    base = base or LiftExperimentConfig()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{source}: not TOML ({err})") from None
    try:
        changes = {}
        for name in ("planner", "servo"):
            if name in data:
                table = data.pop(name)
                if not isinstance(table, dict):
                    raise ValueError(f"{name}: expected a table [{name}]")
                current = getattr(base, name)
                changes[name] = dataclasses.replace(
                    current, **_fields(_TABLES[name], table, f"{name}.")
                )
        if "retargeting" in data:
            table = data.pop("retargeting")
            if not isinstance(table, dict) or set(table) - set(RETARGETING_HINTS):
                raise ValueError(
                    f"retargeting: expected a table with keys among {sorted(RETARGETING_HINTS)}"
                )
            changes["retargeting"] = {
                k: _convert(f"retargeting.{k}", v, RETARGETING_HINTS[k]) for k, v in table.items()
            }
        changes.update(_fields(LiftExperimentConfig, data, ""))
        return dataclasses.replace(base, **changes)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: {err}") from None


def read_config(path: str | Path, base: LiftExperimentConfig | None = None) -> LiftExperimentConfig:
    """``config_from_toml`` of the file ``path``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"--config {path}: cannot read it ({err})") from None
    return config_from_toml(text, base, source=f"--config {path}")
