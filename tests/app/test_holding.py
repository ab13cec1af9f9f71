"""The holding map: which masses postures near the offering pose hold still (real simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment.holding import (
    HoldingMap,
    disc_grid,
    holding_map,
    lift_pose_holding,
    robot_limit,
)


@pytest.mark.parametrize(("per_axis", "count"), [(3, 5), (5, 13), (7, 29)])
def test_disc_grid_keeps_the_grid_points_inside_the_disc(per_axis, count):
    centre = np.array([0.3, -0.2])
    points = disc_grid(centre, 0.5, per_axis)
    assert points.shape == (count, 2)
    assert np.all(np.linalg.norm(points - centre, axis=1) <= 0.5 + 1e-12)
    assert np.any(np.all(np.isclose(points, centre), axis=1))  # odd: the centre is a point


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"centre": np.zeros(3), "radius": 1.0, "per_axis": 3}, "centre"),
        ({"centre": np.zeros(2), "radius": 0.0, "per_axis": 3}, "radius"),
        ({"centre": np.zeros(2), "radius": 1.0, "per_axis": 1}, "per_axis"),
        ({"centre": np.zeros(2), "radius": 1.0, "per_axis": 2}, "per_axis"),
    ],
)
def test_disc_grid_refuses_bad_arguments_by_name(kwargs, named):
    with pytest.raises(ValueError, match=named):
        disc_grid(**kwargs)


def test_summaries_of_a_known_map():
    held = np.array([[True, True, False], [True, False, False], [False, False, False]])
    hmap = HoldingMap(
        points=np.zeros((3, 2)), masses_kg=np.array([0.0, 0.5, 1.0]), held=held,
        centre=np.zeros(2), radius=1.0, hold_steps=10,
    )  # fmt: skip
    np.testing.assert_allclose(hmap.share_held(), [2 / 3, 1 / 3, 0.0])
    np.testing.assert_array_equal(hmap.heaviest_held(), [0.5, 0.0, np.nan])
    assert hmap.max_held_kg() == 0.5
    summary = hmap.summary()
    assert summary["max_held_kg"] == 0.5 and summary["hold_s"] == pytest.approx(0.32)
    none = HoldingMap(np.zeros((1, 2)), np.array([1.0]), np.array([[False]]), np.zeros(2), 1.0, 1)
    assert none.max_held_kg() is None


@pytest.fixture(scope="module")
def teacher():
    from npimitate.experiment import load_teacher

    return load_teacher("synthetic", seed=0, lean_axis=False)


@pytest.mark.slow
def test_the_offering_pose_holds_no_load_but_not_1p5_kg_and_the_squat_holds_both(teacher):
    # docs/robot.md: the offering pose tips forward past about 0.5 kg; the squat's bottom keeps
    # the hips back and the centre of mass low, and holds 1.5 kg
    maps = lift_pose_holding(teacher.latent, teacher.path, [1.5, 0.0], per_axis=3)
    assert set(maps) == {"deepest", "offering"}
    offering, deepest = maps["offering"], maps["deepest"]
    assert offering.points.shape == (5, 2)
    np.testing.assert_array_equal(offering.masses_kg, [0.0, 1.5])
    assert offering.held[:, 0].all() and not offering.held[:, 1].any()
    # near the squat's bottom every posture holds no load, and some hold 1.5 kg as well
    assert deepest.held[:, 0].all() and deepest.held[:, 1].any()
    np.testing.assert_allclose(offering.centre, teacher.path[-1])
    assert offering.radius == pytest.approx(0.5 * np.linalg.norm(teacher.path.std(0)))
    summary = robot_limit(maps)
    assert summary["max_held_kg"] == 0.0 and summary["poses"]["deepest"]["max_held_kg"] == 1.5
    assert summary["masses_kg"] == [0.0, 1.5]


@pytest.mark.slow
def test_with_a_lean_axis_each_disc_posture_is_tried_at_each_lean(teacher):
    from npimitate.experiment import load_teacher
    from npimitate.experiment.holding import HOLDING_LEANS_RAD

    leaning = load_teacher("synthetic", seed=0, lean_axis=True)
    offering = lift_pose_holding(leaning.latent, leaning.path, [0.0], per_axis=3)["offering"]
    leans = len(HOLDING_LEANS_RAD)
    assert offering.points.shape == (5 * leans, 3)
    np.testing.assert_array_equal(offering.points[::5, 2], HOLDING_LEANS_RAD)
    plain = lift_pose_holding(teacher.latent, teacher.path, [0.0], per_axis=3)["offering"]
    np.testing.assert_array_equal(offering.points[:5, :2], plain.points)
    np.testing.assert_array_equal(offering.held[:5], plain.held)  # no lean: the same postures


def test_holding_map_refuses_points_of_the_wrong_shape(teacher):
    with pytest.raises(ValueError, match=r"points: expected shape \(N, 2\).*\(4, 3\)"):
        holding_map(teacher.latent, np.zeros((4, 3)), [0.0])
    with pytest.raises(ValueError, match="masses_kg"):
        holding_map(teacher.latent, np.zeros((4, 2)), [])


@pytest.mark.slow
def test_hold_map_command_writes_its_files_and_refuses_to_overwrite(tmp_path, capsys):
    import json

    from npimitate.cli import main

    out = tmp_path / "hold"
    argv = ["hold-map", "--demo", "synthetic", "--masses", "0,1.5", "--grid", "3"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads((out / "holding_map.json").read_text())
    from npimitate.experiment import load_teacher
    from npimitate.experiment.holding import HOLDING_LEANS_RAD

    teacher = load_teacher("synthetic", seed=0)  # the command's: with the lean of the legs
    expected = robot_limit(lift_pose_holding(teacher.latent, teacher.path, [0.0, 1.5], per_axis=3))
    assert data["robot_limit"]["max_held_kg"] == expected["max_held_kg"]  # the library's answer
    assert set(data["postures"]) == {"deepest", "offering"}
    assert len(data["postures"]["offering"]["held"]) == 5 * len(HOLDING_LEANS_RAD)
    assert (out / "holding_map.png").stat().st_size > 0
    held = f"{expected['max_held_kg']:g} kg"
    assert f"heaviest mass a lift can end with: {held}" in capsys.readouterr().out
    assert main(["hold-map", "--masses", "0", "--grid", "3", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--masses", "0,-1"], "--masses"),
        (["--grid", "2"], "--grid"),
        (["--demo", "no-such-file.bvh"], "--demo"),
        (["--servo", "stiff"], "--servo"),
    ],
)
def test_hold_map_command_refuses_bad_input_in_one_line(argv, named, tmp_path, capsys):
    from npimitate.cli import main

    assert main(["hold-map", *argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert named in err and err.count("\n") == 1


def test_hold_map_command_simulates_the_servo_profile_it_is_given(tmp_path):
    import json

    from npimitate.cli import main
    from npimitate.sim.robot import RIGID

    out = tmp_path / "rigid"
    argv = ["hold-map", "--demo", "synthetic", "--masses", "1.0", "--grid", "3", "--servo", "rigid"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads((out / "holding_map.json").read_text())
    assert data["robot"] == RIGID.as_dict()
    # compliant servos hold nothing heavy near the offering pose (test above); rigid ones hold
    # 1.0 kg there
    assert data["robot_limit"]["max_held_kg"] == 1.0
