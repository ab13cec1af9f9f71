"""``npimitate demo`` and ``load_demonstration``: files written, contract keys, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from npimitate.cli import main
from npimitate.experiment.demonstration import (
    COM_BALANCE_LIMIT,
    LEAD_IN_S,
    MAX_JOINT_SPEED,
    load_demonstration,
)
from npimitate.sim.balance import static_support_positions
from npimitate.sim.lift_task import EPISODE_STEPS, STAND_POSE
from npimitate.sim.retarget import joint_speed

DEMO_KEYS = {
    "source",
    "synthetic",
    "frames",
    "duration_s",
    "latent_dim",
    "explained_variance",
    "clipped_joints",
    "balance",
    "pace",
}


def test_load_the_synthetic_demonstration():
    d = load_demonstration("synthetic", seed=0)
    assert d.source == "synthetic" and d.synthetic
    assert d.joint_angles.shape == (EPISODE_STEPS, 25) and d.frames == EPISODE_STEPS
    assert d.duration_s == pytest.approx(7.008)
    assert d.clipped_joints == ()
    np.testing.assert_array_equal(d.joint_angles, load_demonstration("synthetic").joint_angles)
    with pytest.raises(ValueError):
        d.joint_angles[0, 0] = 1.0  # read-only
    # generated for this robot, it is used as generated (and needs no balancing at 0.2)
    assert d.balance_limit is None and d.balanced_frames == 0
    assert d.balance_record() == {"limit": None, "frames": 0, "max_lean_rad": 0.0}
    assert d.time_scale == 1.0  # its joints stay below MAX_JOINT_SPEED
    np.testing.assert_array_equal(
        load_demonstration("synthetic", balance_limit=0.2).joint_angles, d.joint_angles
    )


@pytest.mark.mocap
def test_load_file_demonstration(mocap_dir):
    path = mocap_dir / "cmu-115-01-pick-up-box-bend-waist.bvh"
    d = load_demonstration(str(path))
    assert not d.synthetic and d.source == str(path)
    shipped = load_demonstration("pick-up")  # the same recording, shipped in the package
    assert shipped.source == "pick-up" and not shipped.synthetic
    np.testing.assert_array_equal(shipped.joint_angles, d.joint_angles)
    # 122 recorded frames after the T-pose, played slower (the shoulders reach 6.3 rad/s),
    # preceded by the lead-in from the standing pose
    assert d.lead_in_frames == round(LEAD_IN_S / d.dt)
    assert d.speed_limit == MAX_JOINT_SPEED and 2.0 < d.time_scale < 3.0
    assert d.frames == round(121 * d.time_scale) + 1 + d.lead_in_frames
    assert joint_speed(d.joint_angles[d.lead_in_frames :]) <= MAX_JOINT_SPEED + 1e-3
    as_recorded = load_demonstration(str(path), speed_limit=None)
    assert as_recorded.frames == 122 + d.lead_in_frames and as_recorded.time_scale == 1.0
    assert d.dropped_tpose
    np.testing.assert_array_equal(d.joint_angles[0], STAND_POSE)
    np.testing.assert_array_equal(d.human_positions[0], d.human_positions[d.lead_in_frames])
    # kinematics only by default: the bend puts the robot's centre of mass 91 % of the way to
    # the toe pads (the test reads the simulator's masses to check it)
    recorded = slice(d.lead_in_frames, None)
    assert d.balance_limit is None and d.balance_lean is None and d.balanced_frames == 0
    assert static_support_positions(d.joint_angles[recorded]).max() > 0.8
    # the centre-of-mass comparison leans the legs back until it is at mid-foot
    com = load_demonstration(str(path), balance_limit=COM_BALANCE_LIMIT)
    assert com.balance_limit == COM_BALANCE_LIMIT and com.balanced_frames > 0
    assert (com.balance_lean[: com.lead_in_frames] == 0).all() and com.balance_lean.max() < 0.3
    after = static_support_positions(com.joint_angles[recorded])
    assert after.max() <= COM_BALANCE_LIMIT + 1e-6
    # recorded frames that needed no lean are the raw ones, bit for bit (the lead-in moves into
    # the first recorded frame, which may have been leaned)
    kept = (com.balance_lean == 0) & (np.arange(com.frames) >= com.lead_in_frames)
    np.testing.assert_array_equal(com.joint_angles[kept], d.joint_angles[kept])


def test_demo_synthetic_writes_the_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["demo", "--demo", "synthetic", "--out", str(out)]) == 0
    summary = json.loads((out / "demo.json").read_text())
    assert set(summary) == DEMO_KEYS
    assert summary["source"] == "synthetic" and summary["synthetic"] is True
    assert summary["frames"] == EPISODE_STEPS and summary["latent_dim"] == 2
    assert len(summary["explained_variance"]) == 2 and sum(summary["explained_variance"]) > 0.95
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(out / "latent_path.nc", engine="h5netcdf") as ds:
        # the two principal axes and the lean of the legs
        assert ds["z"].shape == (EPISODE_STEPS, 3)
        assert ds["components"].shape == (25, 3)
        assert ds.attrs["synthetic"] == 1
        z = ds["z"].values
    # The lift's shape in latent space: it leaves the start, is farthest from it mid-way (the
    # bend), and ends somewhere else (the offer), not back at the start.
    dist = np.linalg.norm(z - z[0], axis=1)
    assert 0.25 * len(z) < np.argmax(dist) < 0.6 * len(z)
    assert dist[-1] > 0.5 * dist.max()
    for name in ("latent_path.png", "filmstrip.png"):
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.rglob(".*tmp*")), "no temporary files left behind"
    assert "explain" in capsys.readouterr().out
    # An existing non-empty folder is refused without --force.
    assert main(["demo", "--out", str(out)]) == 2
    assert "already holds files" in capsys.readouterr().err


@pytest.mark.mocap
def test_demo_pick_up_clip(mocap_dir, tmp_path):
    out = tmp_path / "cmu"
    path = mocap_dir / "cmu-115-01-pick-up-box-bend-waist.bvh"
    assert main(["demo", "--demo", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "demo.json").read_text())
    assert summary["synthetic"] is False and summary["frames"] > 2 * 122
    assert summary["pace"]["speed_limit_rad_s"] == MAX_JOINT_SPEED
    assert 2.0 < summary["pace"]["time_scale"] < 3.0
    assert 0.5 < sum(summary["explained_variance"]) <= 1.0
    # kinematics only: the planner learns the lean along its lean axis
    assert summary["balance"] == {
        "limit": None, "frames": 0, "max_lean_rad": 0.0, "lean_axis": True
    }


@pytest.mark.mocap
def test_demo_retargeting_rules_can_be_switched_off(mocap_dir, tmp_path):
    out = tmp_path / "cmu-raw"
    path = mocap_dir / "cmu-115-01-pick-up-box-bend-waist.bvh"
    argv = ["demo", "--demo", str(path), "--balance-limit", "none", "--max-joint-speed", "none"]
    assert main(argv + ["--out", str(out)]) == 0
    summary = json.loads((out / "demo.json").read_text())
    assert summary["balance"] == {
        "limit": None, "frames": 0, "max_lean_rad": 0.0, "lean_axis": True
    }
    assert summary["pace"] == {"speed_limit_rad_s": None, "time_scale": 1.0}
    raw = load_demonstration(path, balance_limit=None, speed_limit=None)
    assert summary["frames"] == raw.frames < 0.5 * load_demonstration(path).frames


@pytest.mark.parametrize(
    ("option", "value"),
    [("--balance-limit", "1"), ("--balance-limit", "-1.5"), ("--balance-limit", "toes"),
     ("--max-joint-speed", "0"), ("--max-joint-speed", "-2"), ("--max-joint-speed", "inf"),
     ("--max-joint-speed", "fast")],
)  # fmt: skip
@pytest.mark.parametrize("command", ["demo", "plan"])
def test_bad_retargeting_rule_is_a_one_line_error(command, option, value, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [command, option, value, "--out", str(out)]
    argv += ["--mass", "0"] if command == "plan" else []
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and option in err and value in err, err
    assert not out.exists()


@pytest.mark.parametrize(("flag", "given"), [(["--lean-axis"], True), (["--no-lean-axis"], False),
                                             ([], None)])  # fmt: skip
def test_the_lean_axis_options_reach_the_teacher(flag, given, monkeypatch, tmp_path):
    seen = {}

    def load_teacher(source, **options):
        seen.update(options)
        raise ValueError("stop here")

    monkeypatch.setattr("npimitate.experiment.teacher.load_teacher", load_teacher)
    assert main(["demo", "--demo", "synthetic", *flag, "--out", str(tmp_path / "run")]) == 2
    assert seen.get("lean_axis") is given  # not given: load_teacher's own default


def test_demo_malformed_file_names_file_and_line(tmp_path, capsys):
    bad = tmp_path / "broken.bvh"
    bad.write_text(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Qrotation\n"
        "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n"
    )
    assert main(["demo", "--demo", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "broken.bvh, line 5" in err and "unknown channel 'Qrotation'" in err


def test_demo_missing_file(tmp_path, capsys):
    assert main(["demo", "--demo", str(tmp_path / "none.bvh"), "--out", str(tmp_path / "o")]) == 2
    assert "none.bvh" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
