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
from pathlib import Path

from npimitate.inference.planner_config import PlannerConfig
from npimitate.lift_config import LiftExperimentConfig
from npimitate.sim.robot import ServoProfile

NONE = "none"
_TABLES = {"planner": PlannerConfig, "servo": ServoProfile}
_RETARGETING_KEYS = ("balance_limit", "speed_limit")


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


def _convert(owner: str, name: str, value, default, optional: bool):
    where = f"{owner}{name}"
    if value == NONE and optional:
        return None
    if isinstance(default, bool) or (default is None and isinstance(value, bool)):
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list):
            raise ValueError(f"{where}: expected a list, got {value!r}")
        return tuple(float(v) if isinstance(v, int | float) else v for v in value)
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if default is not None and not isinstance(value, type(default)):
        raise ValueError(
            f"{where}: expected {type(default).__name__}"
            + (f" or {NONE!r}" if optional else "") + f", got {value!r}"
        )  # fmt: skip
    return value


def _fields(cls, table: dict, base, owner: str) -> dict:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ValueError(f"{owner}{unknown[0]}: not a setting (expected one of {sorted(fields)})")
    return {
        name: _convert(owner, name, value, getattr(base, name), "None" in str(fields[name].type))
        for name, value in table.items()
    }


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
                    current, **_fields(_TABLES[name], table, current, f"{name}.")
                )
        if "retargeting" in data:
            table = data.pop("retargeting")
            if not isinstance(table, dict) or set(table) - set(_RETARGETING_KEYS):
                raise ValueError(f"retargeting: expected a table with keys {_RETARGETING_KEYS}")
            changes["retargeting"] = {k: None if v == NONE else v for k, v in table.items()}
        changes.update(_fields(LiftExperimentConfig, data, base, ""))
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
