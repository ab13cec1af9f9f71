"""MuJoCo side: the HOAP-2-class humanoid, the lift task, sensors, rollouts, mocap import.

Knows nothing about NumPyro. Importing it imports MuJoCo whatever ``MUJOCO_GL`` says: MuJoCo
checks that variable when it is imported and refuses a value it does not know, though only
drawing needs it. The value is left as it was, and ``npimitate.sim.render`` checks it where
drawing starts. Importing it also registers the Gymnasium environment
``npimitate/HumanoidLift-v0`` (``npimitate.sim.gym_env``).
"""

import os as _os

try:
    import mujoco as _mujoco  # noqa: F401
except RuntimeError as _error:
    if "MUJOCO_GL" not in str(_error):
        raise
    _requested = _os.environ.pop("MUJOCO_GL")
    try:
        import mujoco as _mujoco  # noqa: F401
    finally:
        _os.environ["MUJOCO_GL"] = _requested

from npimitate.sim.gym_env import register as _register_gymnasium_env  # noqa: E402

_register_gymnasium_env()  # npimitate/HumanoidLift-v0
