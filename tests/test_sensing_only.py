"""The robot knows only what it senses: outside the simulator no code reads the MuJoCo model's
masses, inertias or centres of mass, and nothing the default run calls hands such a quantity
(or one computed from it) to the planner, the policy or the retargeting."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# MjModel / MjData fields that carry the robot's mass distribution
PHYSICAL = {
    "body_mass", "body_subtreemass", "body_inertia", "body_ipos", "body_iquat", "subtree_com",
    "xipos", "ximat", "cinert", "cdof", "geom_rbound", "body_invweight0", "dof_invweight0",
    "actuator_acc0", "qM", "qLD",
}  # fmt: skip
# the simulator's functions computed from them: the centre-of-mass comparison and the weight
FROM_PHYSICAL = {"balance_postures", "static_support_positions", "SupportGeometry",
                 "robot_mass", "robot_weight_n"}  # fmt: skip
# the one module outside sim/ that may call them: the retargeting's named comparison,
# ``balance_limit``, off by default
COMPARISON = {"npimitate/experiment/demonstration.py": {"balance_postures"}}
CODE = [REPO / d for d in ("npimitate", "models", "inference", "benchmarks", "studies", "docs")]


def _names(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.alias):
            names.add(node.name.rsplit(".", 1)[-1])
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            names.add(node.value)  # getattr(model, "body_mass")
    return names


def test_no_module_outside_the_simulator_reads_the_robot_s_masses():
    offenders = {}
    for folder in CODE:
        for path in folder.rglob("*.py"):
            rel = path.relative_to(REPO).as_posix()
            used = _names(path)
            bad = (used & PHYSICAL) | ((used & FROM_PHYSICAL) - COMPARISON.get(rel, set()))
            if bad:
                offenders[rel] = sorted(bad)
    assert not offenders, f"physical quantities read outside sim/: {offenders}"


def test_the_simulator_s_mass_readers_serve_only_the_simulation():
    # inside sim/, only the centre-of-mass comparison and the robot description compute from the
    # masses; the rollouts, the task and the sensors read what a sensor reads
    # (lift_task reads the held object's mass: the task parameter the experiment sets)
    allowed = {"sim/balance.py", "sim/robot.py", "sim/lift_task.py"}
    offenders = {}
    for path in (REPO / "sim").rglob("*.py"):
        rel = path.relative_to(REPO).as_posix()
        bad = _names(path) & (PHYSICAL | FROM_PHYSICAL) - {"qM", "qLD"}
        if bad and rel not in allowed:
            offenders[rel] = sorted(bad)
    assert not offenders, f"sim modules reading masses beyond the simulation: {offenders}"


def test_the_default_run_never_calls_the_centre_of_mass_comparison(monkeypatch):
    from npimitate.experiment import demonstration
    from npimitate.experiment.lift_config import LiftExperimentConfig

    def refuse(*args, **kwargs):
        raise AssertionError("the default run called the centre-of-mass comparison")

    monkeypatch.setattr(demonstration, "balance_postures", refuse)
    config = LiftExperimentConfig()
    assert config.retargeting.get("balance_limit") is None
    demo = demonstration.load_demonstration(config.demo, **config.retargeting)
    assert demo.balance_limit is None and demo.balanced_frames == 0
