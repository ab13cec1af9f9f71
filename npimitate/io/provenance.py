"""What a plan was made from, as its folder's ``plan.json`` records it, and the check that plans
used together were made from the same.

A plan is only meaningful in the latent space and on the robot it was made with: the
demonstration, the seed of the latent space, the retargeting rules that turned the demonstration
into robot postures (``npimitate.experiment.demonstration``: balance and pacing) and the servo gains
simulated. ``plan_origin_record`` writes them into ``plan.json`` (``npimitate plan`` and every
plan of ``npimitate lift``); ``common_origin`` reads them back from several plan folders and
refuses plans made from different ones, so that ``npimitate evaluate`` rebuilds the teacher and
the robot the plans were made with rather than its defaults.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from npimitate.experiment.demonstration import SYNTHETIC, demo_file, retargeting_from_records
from npimitate.io.plan_io import PLAN_FILE, SUMMARY_FILE, lift_plan_folder
from npimitate.sim.robot import MAX_MASS_KG, ServoProfile


def demo_sha256(demo: str) -> str | None:
    """The SHA-256 of the demonstration's file (None for the synthetic lift, which has none)."""
    from npimitate.io.runfolder import file_sha256

    path = demo_file(demo)
    return None if path is None else file_sha256(path)


def plan_origin_record(teacher, *, demo: str, seed: int, servo) -> dict:
    """The ``plan.json`` keys that say what a plan was made from: ``demo`` (as given) and
    ``demo_sha256`` (its file's content), ``seed`` (of the latent space), ``balance`` and
    ``pace`` (the ``npimitate.experiment.teacher.Teacher``'s balancing and the demonstration's pace
    records) and ``robot`` (the ``servo`` profile simulated)."""
    return {
        "demo": str(demo),
        "demo_sha256": demo_sha256(str(demo)),
        "seed": int(seed),
        "balance": teacher.balance_record(),
        "pace": teacher.demo.pace_record(),
        "robot": servo.as_dict(),
    }


@dataclasses.dataclass(frozen=True)
class PlanOrigin:
    """What plans were made from; a field is None where no ``plan.json`` recorded it.

    Attributes:
        demo: the demonstration as given to the command that planned (``"synthetic"`` or a path).
        seed: the seed of the latent space.
        retargeting: ``load_demonstration`` options (``balance_limit``, ``speed_limit``).
        servo: ``npimitate.sim.robot.ServoProfile`` simulated.
    """

    demo: str | None = None
    seed: int | None = None
    retargeting: tuple[tuple[str, float | None], ...] | None = None
    servo: object | None = None

    @property
    def retargeting_options(self) -> dict:
        """``retargeting`` as keyword arguments (empty where unknown: the defaults)."""
        return dict(self.retargeting or ())


def plan_summary(folder: str | os.PathLike) -> dict:
    """``folder/plan.json``, checked (``check_plan_summary``), its demonstration found here with
    the recorded hash.

    Raises:
        ValueError: there is no ``plan.json``, or it is not a readable record of a plan (the
            message names the file, and the key where one is wrong).
    """
    path = Path(folder) / SUMMARY_FILE
    if not path.is_file():
        raise ValueError(
            f"{folder}: no {SUMMARY_FILE}, so nothing says which demonstration, seed and robot "
            "the plan was made with; use a folder written by `npimitate plan` or `lift`"
        )
    record = check_plan_summary(path)
    _check_demo_file(path, record)
    return record


def plan_origin(folder: str | os.PathLike) -> PlanOrigin:
    """The origin recorded in ``folder/plan.json`` (``plan_summary``).

    Raises:
        ValueError: as ``plan_summary``.
    """
    record = plan_summary(folder)
    robot = record.get("robot")
    retargeting = retargeting_from_records(record.get("balance"), record.get("pace"))
    return PlanOrigin(
        demo=record.get("demo"),
        seed=record.get("seed"),
        retargeting=tuple(sorted(retargeting.items())) if retargeting else None,
        servo=ServoProfile.from_dict(robot) if robot else None,
    )


PLAN_SUMMARY_KEYS = ("mass_kg", "stable", "demo", "demo_sha256", "seed", "balance", "pace",
                     "robot")  # fmt: skip
"""The keys every ``plan.json`` holds: what the plan is and what it was made from."""


def _check_demo_file(path: Path, record: dict) -> None:
    """The demonstration ``plan.json`` names is found from here and is the file the plan was
    made from (``demo_sha256``)."""
    demo = record["demo"]
    if demo == SYNTHETIC:
        return
    file = demo_file(demo)
    if not file.is_file():
        raise ValueError(
            f"{path}: demo: the demonstration the plan was made from, {demo}, is not a file "
            "here; run the command where that path leads to it"
        )
    if demo_sha256(demo) != record["demo_sha256"]:
        raise ValueError(
            f"{path}: demo: {demo} is not the file the plan was made from (its SHA-256 differs "
            "from demo_sha256)"
        )


def check_plan_summary(path: Path) -> dict:
    """``plan.json`` read and checked: a JSON object with every key of ``PLAN_SUMMARY_KEYS``,
    each of the type and range a plan has (``mass_kg`` a finite mass 0..``MAX_MASS_KG``,
    ``stable`` true or false, ``demo`` a string and ``demo_sha256`` its file's hash (null for
    the synthetic lift), ``seed`` an integer 0..2^32-1, ``balance`` and ``pace`` retargeting
    records, ``robot`` a servo profile record).

    Raises:
        ValueError: naming the file, the key and what was expected.
    """
    try:
        record = json.loads(path.read_text(encoding="utf-8-sig"),
                            parse_constant=_refuse_constant)  # fmt: skip
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as err:
        raise ValueError(f"{path}: not a readable plan summary ({err})") from None
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(record).__name__}")

    def bad(key, expected):
        raise ValueError(f"{path}: {key}: expected {expected}, got {record[key]!r}")

    missing = [key for key in PLAN_SUMMARY_KEYS if key not in record]
    if missing:
        raise ValueError(
            f"{path}: {missing[0]}: missing (a plan.json holds {', '.join(PLAN_SUMMARY_KEYS)})"
        )
    mass = record["mass_kg"]
    if not (isinstance(mass, int | float) and not isinstance(mass, bool)
            and 0 <= mass <= MAX_MASS_KG):  # fmt: skip
        bad("mass_kg", f"a mass 0-{MAX_MASS_KG:g} kg (a number)")
    if not isinstance(record["stable"], bool):
        bad("stable", "true or false")
    if not isinstance(record["demo"], str):
        bad("demo", "a demonstration name or path (a string)")
    digest = record["demo_sha256"]
    if record["demo"] == SYNTHETIC:
        if digest is not None:
            bad("demo_sha256", "null (the synthetic lift has no file)")
    elif not (isinstance(digest, str) and len(digest) == 64
              and all(c in "0123456789abcdef" for c in digest)):  # fmt: skip
        bad("demo_sha256", "the demonstration file's SHA-256 (64 hex digits)")
    seed = record["seed"]
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        bad("seed", "an integer 0..4294967295")
    def number_or_null(value) -> bool:
        return value is None or (isinstance(value, int | float) and not isinstance(value, bool))

    for key, field in (("balance", "limit"), ("pace", "speed_limit_rad_s")):
        value = record[key]
        if not (isinstance(value, dict) and field in value and number_or_null(value[field])):
            bad(key, f"an object with a numeric or null {field!r}")
    try:
        ServoProfile.from_dict(record["robot"])
    except (TypeError, KeyError, ValueError) as err:
        raise ValueError(
            f"{path}: robot: expected servo_kp > 0, servo_kv >= 0 and servo_interpolate "
            f"true or false ({err})"
        ) from None
    return record


def read_checked_plan(folder: str | os.PathLike, option: str = "--plan"):
    """``plan.nc`` of a plan folder that lies in a complete, unchanged run folder
    (``runfolder.require_complete``), with a ``plan.json`` (``check_plan_summary``) whose mass
    and stability are those of ``plan.nc``: what every command that reads a plan reads.

    Raises:
        ValueError: naming ``option``, the file and the key that is wrong.
    """
    from npimitate.io.plan_io import read_plan
    from npimitate.io.runfolder import require_complete

    require_complete(folder, option)
    path = Path(folder) / SUMMARY_FILE
    try:
        summary = plan_summary(folder)
        ds = read_plan(folder)
    except (OSError, ValueError) as err:
        raise ValueError(f"{option}: {err}") from None
    if float(summary["mass_kg"]) != float(ds.attrs["mass_kg"]):
        raise ValueError(
            f"{option}: {path}: mass_kg: {summary['mass_kg']!r}, where {PLAN_FILE} holds "
            f"{float(ds.attrs['mass_kg'])!r}"
        )
    if summary["stable"] != bool(int(ds.attrs["stable"])):
        raise ValueError(
            f"{option}: {path}: stable: {summary['stable']!r}, where {PLAN_FILE} holds "
            f"{bool(int(ds.attrs['stable']))!r}"
        )
    return ds


def _check_report(path: Path, report) -> None:
    """The keys of ``report.json`` that ``lift_run_origin`` reads, with their types."""
    def fail(key, expected):
        raise ValueError(f"{path}: {key}: expected {expected}")

    if not isinstance(report, dict):
        fail("(the file)", "a JSON object")
    if not str(report.get("schema", "")).startswith("npimitate.lift/"):
        fail("schema", "'npimitate.lift/N'")
    demo = report.get("demo")
    if not isinstance(demo, dict) or not isinstance(demo.get("source"), str):
        fail("demo.source", "a demonstration name or path")
    seed = report.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail("seed", "an integer >= 0")
    policy = report.get("policy")
    trained = policy.get("trained_on_kg") if isinstance(policy, dict) else None
    if not isinstance(trained, list) or not trained or not all(
            isinstance(m, int | float) and not isinstance(m, bool) and m >= 0 for m in trained):
        fail("policy.trained_on_kg", "a list of masses >= 0 kg")


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def _describe(field: str, value) -> str:
    if field == "servo":
        return f"{value.name} (kp {value.kp:g}, kv {value.kv:g})"
    if field == "retargeting":
        return ", ".join(f"{k} {v}" for k, v in value)
    return str(value)


def same_demo(a: str, b: str) -> bool:
    """Whether two demonstration sources name the same demonstration: equal, the same file by
    two paths, or, where one of them is not found from here (a path recorded relative to where
    another command ran), files of the same name."""
    if a == b:
        return True
    if "synthetic" in (a, b):
        return False
    first, second = Path(a), Path(b)
    if first.is_file() and second.is_file():
        return first.resolve() == second.resolve()
    return first.name == second.name


def common_origin(folders) -> PlanOrigin:
    """The origin shared by the plan folders; a field none of them records stays None.

    Raises:
        ValueError: two folders record different values of a field (the message names the
            field, the folders and their values).
    """
    origins = {str(f): plan_origin(f) for f in folders}
    shared = {}
    labels = {
        "demo": "demonstrations",
        "seed": "latent-space seeds",
        "retargeting": "retargeting rules",
        "servo": "servo profiles",
    }
    for field, label in labels.items():
        seen = {f: getattr(o, field) for f, o in origins.items() if getattr(o, field) is not None}
        values = list(seen.values())
        same = same_demo if field == "demo" else (lambda a, b: a == b)
        if any(not same(values[0], v) for v in values[1:]):
            listed = "; ".join(f"{f}: {_describe(field, v)}" for f, v in seen.items())
            raise ValueError(
                f"the plans were made with different {label} ({listed}); use plans of one "
                "teacher and one robot together"
            )
        shared[field] = values[0] if values else None
    return PlanOrigin(**shared)


def lift_run_origin(run: str | os.PathLike) -> dict:
    """What the ``npimitate lift`` run folder ``run`` was made from, from its ``report.json``:
    ``demo``, ``seed``, ``trained_on_kg``, ``plan_folders`` (the training plans' folders, in the
    order of ``trained_on_kg``), ``retargeting`` (``load_teacher`` options), ``servo``
    (``ServoProfile``, or None where the report predates recording them) and the whole ``report``.
    The studies in ``studies/`` rebuild a finished run's teacher, robot and histories from it.

    Raises:
        ValueError: the run folder is not complete (``runfolder.require_complete``), or its
            report is not a ``npimitate.lift`` report (the message names the file and the key).
    """
    from npimitate.io.runfolder import require_complete

    require_complete(run)
    path = Path(run) / "report.json"
    try:
        report = json.loads(path.read_text(), parse_constant=_refuse_constant)
    except FileNotFoundError:
        raise FileNotFoundError(f"{run}: no report.json; is it a `npimitate lift` run?") from None
    except (json.JSONDecodeError, ValueError) as err:
        raise ValueError(f"{path}: not readable JSON ({err})") from None
    _check_report(path, report)
    demo = report["demo"]
    robot = report.get("robot")
    trained = [float(m) for m in report["policy"]["trained_on_kg"]]
    return {
        "demo": demo["source"],
        "seed": int(report["seed"]),
        "trained_on_kg": trained,
        "plan_folders": [lift_plan_folder(run, m) for m in trained],
        "retargeting": retargeting_from_records(demo.get("balance"), demo.get("pace")),
        "servo": ServoProfile.from_dict(robot) if robot else None,
        "report": report,
    }
