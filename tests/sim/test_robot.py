"""The MJCF model: compiles cleanly, everything named, the published figures, the object's mass."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from npimitate.sim.joints import JOINT_LIMITS, JOINT_NAMES
from npimitate.sim.robot import (
    OBJECT_BODY,
    RobotIndex,
    check_actuator_order,
    load_model,
    robot_mass,
    set_object_mass,
)
from npimitate.sim.sensors import PRESSURE_SENSORS, read_sensor, sensor_slice

PUBLISHED_MASS = 7.16


@pytest.fixture
def model() -> mujoco.MjModel:
    return load_model()


def test_compiles_and_steps_without_any_mujoco_warning(model):
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        fresh = load_model()
        data = mujoco.MjData(fresh)
        for _ in range(200):
            mujoco.mj_step(fresh, data)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert messages == []
    assert all(w.number == 0 for w in data.warning)


def test_every_element_is_named(model):
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: model.nsite,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor,
        mujoco.mjtObj.mjOBJ_EQUALITY: model.neq,
    }
    for kind, count in kinds.items():
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(start, count):
            assert mujoco.mj_id2name(model, kind, i), f"unnamed {kind} {i}"


def test_25_hinges_named_and_limited_as_the_joint_table(model):
    hinges = [
        model.joint(i).name
        for i in range(model.njnt)
        if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert sorted(hinges) == sorted(JOINT_NAMES)
    assert model.jnt_type[model.joint("root").id] == mujoco.mjtJoint.mjJNT_FREE
    ranges = np.array([model.joint(n).range for n in JOINT_NAMES])
    np.testing.assert_allclose(ranges, JOINT_LIMITS)
    check_actuator_order(model)
    index = RobotIndex.of(model)
    np.testing.assert_allclose(model.actuator_ctrlrange[index.actuator_ids], JOINT_LIMITS)


def test_servos_are_torque_limited_to_the_rating(model):
    for name in JOINT_NAMES:
        lo, hi = model.actuator(name).forcerange
        limit = 1.0 if "grip" in name else 9.0
        assert (lo, hi) == (-limit, limit), name
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_total_mass_and_height_match_the_published_figures(model):
    assert robot_mass(model) == pytest.approx(PUBLISHED_MASS, rel=0.05)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    head = model.geom("head_geom")
    top = data.geom_xpos[head.id, 2] + head.size[2]
    assert 0.45 < top < 0.55


@pytest.mark.parametrize("mass", [0.0, 0.7, 2.5])
def test_object_mass_is_set_on_the_compiled_model(model, mass):
    body = model.body(OBJECT_BODY).id
    set_object_mass(model, mass)
    assert model.body_mass[body] == mass
    radius = model.geom("object_geom").size[0]
    np.testing.assert_allclose(model.body_inertia[body], 0.4 * mass * radius**2)
    assert robot_mass(model) == pytest.approx(PUBLISHED_MASS, rel=0.05)
    carried = model.body_subtreemass[model.body("pelvis").id]
    assert carried == pytest.approx(robot_mass(model) + mass)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "heavy"])
def test_bad_mass_raises(model, bad):
    with pytest.raises(ValueError, match="mass"):
        set_object_mass(model, bad)


def test_sensors_read_by_name(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert read_sensor(model, data, "torso_gyro").shape == (3,)
    for name in PRESSURE_SENSORS:
        assert read_sensor(model, data, name).shape == (1,)
    assert len(PRESSURE_SENSORS) == 8
    with pytest.raises(ValueError, match="sensor name"):
        sensor_slice(model, "no_such_sensor")
