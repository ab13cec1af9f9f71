"""``npimitate.io.provenance``: what plans were made from, read back from their plan.json, and the
refusal of plans made from different teachers or robots."""

from __future__ import annotations

import json

import pytest
from plan_folders import mark_complete

from npimitate.experiment.demonstration import load_demonstration, retargeting_from_records
from npimitate.experiment.teacher import load_teacher
from npimitate.io.provenance import (
    SUMMARY_FILE,
    common_origin,
    demo_sha256,
    lift_run_origin,
    plan_origin,
    plan_origin_record,
    same_demo,
)
from npimitate.sim.robot import ServoProfile


def write_origin(folder, **changes):
    """A plan folder whose plan.json holds the origin of a synthetic-lift plan, with ``changes``
    (a ``demo`` file's hash is that of the file, which must exist)."""
    folder.mkdir(parents=True)
    record = {
        "mass_kg": 0.0,
        "stable": True,
        "demo": "synthetic",
        "demo_sha256": None,
        "seed": 0,
        "balance": {"limit": None, "frames": 0, "max_lean_rad": 0.0},
        "pace": {"speed_limit_rad_s": 2.5, "time_scale": 1.0},
        "robot": {"servo_kp": 40.0, "servo_kv": 2.0},
    }
    record.update(changes)
    if record["demo"] != "synthetic":
        record["demo_sha256"] = demo_sha256(record["demo"])
    (folder / SUMMARY_FILE).write_text(json.dumps(record))
    return folder


def test_record_round_trips_to_the_options_that_rebuild_the_teacher(tmp_path):
    options = {"balance_limit": 0.1, "speed_limit": 0.5, "lean_axis": True}
    teacher = load_teacher("synthetic", seed=3, **options)
    record = plan_origin_record(
        teacher, demo="synthetic", seed=3, servo=ServoProfile(kp=150.0, kv=5.0)
    )
    folder = tmp_path / "plan"
    folder.mkdir()
    (folder / SUMMARY_FILE).write_text(json.dumps({"mass_kg": 0.0, "stable": True, **record}))
    origin = plan_origin(folder)
    assert origin.demo == "synthetic" and origin.seed == 3
    assert origin.servo == ServoProfile(kp=150.0, kv=5.0)
    assert origin.retargeting_options == options
    rebuilt = load_teacher("synthetic", seed=3, **origin.retargeting_options)
    assert rebuilt.demo.frames == teacher.demo.frames > 219  # paced to 0.5 rad/s: slower
    assert (rebuilt.demo.joint_angles == teacher.demo.joint_angles).all()
    assert rebuilt.latent.added_axes == 1 and (rebuilt.path == teacher.path).all()


def test_a_folder_without_plan_json_is_refused(tmp_path):
    (tmp_path / "bare").mkdir()
    with pytest.raises(ValueError, match="bare: no plan.json"):
        plan_origin(tmp_path / "bare")
    with pytest.raises(ValueError, match="no plan.json"):
        common_origin([write_origin(tmp_path / "a"), tmp_path / "bare"])
    assert retargeting_from_records(None, None) == {}


def test_agreeing_plans_share_their_origin(tmp_path):
    a = write_origin(tmp_path / "a")
    b = write_origin(tmp_path / "b")
    origin = common_origin([a, b])
    assert origin.demo == "synthetic" and origin.seed == 0
    assert origin.servo == ServoProfile(kp=40.0, kv=2.0)
    assert origin.retargeting_options == {"balance_limit": None, "speed_limit": 2.5}


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"demo": "clip.bvh"}, ["demonstrations", "synthetic", "clip.bvh"]),
        ({"seed": 4}, ["latent-space seeds", "4"]),
        ({"pace": {"speed_limit_rad_s": None, "time_scale": 1.0}}, ["retargeting rules", "None"]),
        ({"balance": {"limit": 0.2, "frames": 3, "max_lean_rad": 0.1}}, ["balance_limit 0.2"]),
        ({"robot": {"servo_kp": 150.0, "servo_kv": 5.0}},
         ["servo profiles", "custom (kp 150, kv 5)"]),
    ],
)
def test_plans_made_differently_are_refused_with_both_named(tmp_path, changes, words,
                                                             monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clip.bvh").write_text("")
    a = write_origin(tmp_path / "a")
    b = write_origin(tmp_path / "b", **changes)
    with pytest.raises(ValueError) as err:
        common_origin([a, b])
    message = str(err.value)
    assert str(a) in message and str(b) in message
    for word in words:
        assert word in message, (word, message)


def test_the_same_file_given_two_ways_is_one_demonstration(tmp_path, monkeypatch):
    clip = tmp_path / "clip.bvh"
    clip.write_text("")
    monkeypatch.chdir(tmp_path)
    a = write_origin(tmp_path / "a", demo="clip.bvh")
    b = write_origin(tmp_path / "b", demo=str(clip))
    assert common_origin([a, b]).demo == "clip.bvh"


def test_a_recorded_relative_path_matches_the_file_of_that_name(tmp_path, monkeypatch):
    clip = tmp_path / "data" / "clip.bvh"
    clip.parent.mkdir()
    clip.write_text("")
    other = tmp_path / "data" / "other.bvh"
    other.write_text("")
    monkeypatch.chdir(tmp_path)  # the plans were made elsewhere, from "../mocap/clip.bvh"
    assert same_demo("../mocap/clip.bvh", str(clip))
    assert not same_demo("../mocap/clip.bvh", str(other))
    assert not same_demo(str(clip), str(other))  # two files found: they must be one
    assert not same_demo("synthetic", "builtin.bvh")


def test_unreadable_plan_json_names_the_file(tmp_path):
    folder = tmp_path / "plan"
    folder.mkdir()
    (folder / SUMMARY_FILE).write_text("{not json")
    with pytest.raises(ValueError, match="plan.json: not a readable plan summary"):
        plan_origin(folder)


def test_a_lift_runs_origin_rebuilds_its_teacher_and_robot(tmp_path):
    demonstration = load_demonstration("synthetic", balance_limit=None, speed_limit=0.5)
    report = {
        "schema": "npimitate.lift/4",
        "demo": {"source": "synthetic", "balance": demonstration.balance_record(),
                 "pace": demonstration.pace_record()},
        "seed": 4,
        "policy": {"trained_on_kg": [0, 0.5]},
        "robot": {"servo_kp": 150.0, "servo_kv": 5.0},
    }  # fmt: skip
    (tmp_path / "report.json").write_text(json.dumps(report))
    with pytest.raises(ValueError, match="not a complete run folder"):
        lift_run_origin(tmp_path)
    mark_complete(tmp_path)
    origin = lift_run_origin(tmp_path)
    assert (origin["demo"], origin["seed"], origin["trained_on_kg"]) == ("synthetic", 4, [0.0, 0.5])
    assert origin["plan_folders"] == [tmp_path / "plans" / "0p00kg", tmp_path / "plans" / "0p50kg"]
    assert origin["retargeting"] == {"balance_limit": None, "speed_limit": 0.5}
    assert origin["servo"] == ServoProfile(kp=150.0, kv=5.0)
    for key, bad in (("seed", "x"), ("schema", "other/1"), ("policy", {"trained_on_kg": []})):
        (tmp_path / "report.json").write_text(json.dumps({**report, key: bad}))
        with pytest.raises(ValueError, match="report.json differs"):
            lift_run_origin(tmp_path)  # the manifest sees the edit
        mark_complete(tmp_path)
        with pytest.raises(ValueError, match=key):
            lift_run_origin(tmp_path)  # and so does the report's own check
    del report["robot"]  # a report without the robot
    (tmp_path / "report.json").write_text(json.dumps(report))
    mark_complete(tmp_path)
    assert lift_run_origin(tmp_path)["servo"] is None


def test_a_folder_that_is_not_a_lift_run_is_named(tmp_path):
    with pytest.raises(ValueError, match="not a complete run folder"):
        lift_run_origin(tmp_path)
    mark_complete(tmp_path)
    with pytest.raises(FileNotFoundError, match="no report.json"):
        lift_run_origin(tmp_path)
    (tmp_path / "report.json").write_text("{truncated")
    mark_complete(tmp_path)
    with pytest.raises(ValueError, match="report.json: not readable JSON"):
        lift_run_origin(tmp_path)
