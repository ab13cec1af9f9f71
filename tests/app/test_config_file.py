"""The lift configuration as TOML: every valid configuration reads back equal to itself, every
value a file can hold ends in a configuration or a one-line refusal naming the key, and a file is
checked by the same rules as the options."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from npimitate.cli import main
from npimitate.experiment.histories import POLICY_INPUTS
from npimitate.experiment.lift_config import COUNTS, MASS_LISTS, LiftExperimentConfig
from npimitate.inference.planner_config import LARGEST, PlannerConfig
from npimitate.io.config_file import RETARGETING_HINTS, config_from_toml, config_to_toml
from npimitate.models.gp_policy import POLICY_PRIOR_MEANS
from npimitate.models.kernels import KERNELS
from npimitate.sim.robot import MAX_MASS_KG, ServoProfile

MASS = st.floats(0.0, MAX_MASS_KG, allow_nan=False).map(lambda m: round(m, 3))


def masses(longest: int):
    return st.lists(MASS, min_size=1, max_size=min(longest, 12)).map(tuple)


PLANNER = st.fixed_dictionaries(
    {},
    optional={
        "max_trials": st.integers(1, LARGEST["max_trials"]),
        "explore_rollouts": st.integers(1, LARGEST["explore_rollouts"]),
        "explore_scale": st.floats(0.01, 5.0),
        "sigma_e": st.floats(0.01, 2.0),
        "lean_scale": st.floats(0.01, 1.0),
        "balance_phases": st.sampled_from([0, 2, 5, 12]),
        "sigma_final": st.none() | st.floats(0.001, 1.0),
        "dynamics_kernel": st.sampled_from(["se", "matern52"]),
        "map_steps": st.integers(1, 5000),
        "plan_posterior": st.booleans(),
        "time_limit_s": st.none() | st.floats(1.0, 86_400.0),
        "dynamics_noise_prior": st.tuples(st.floats(-5.0, 1.0), st.floats(0.1, 3.0)),
    },
)
"""Non-default planner settings of several types (counts, scales, optional, choices, pairs)."""

FIELDS = {
    "demo": st.sampled_from(["pick-up", "synthetic", "clips/some lift.bvh", 'a "quoted" path']),
    **{name: st.integers(low, high) for name, (low, high) in COUNTS.items()},
    **{name: masses(longest) for name, longest in MASS_LISTS.items()},
    "compare_mass_kg": MASS,
    "kernel": st.sampled_from(sorted(KERNELS)),
    "policy_noise": st.sampled_from(["select", "map"]) | st.floats(1e-6, 1.0),
    "policy_mean": st.sampled_from(sorted({*POLICY_PRIOR_MEANS, "select"})),
    "policy_inputs": st.sampled_from(POLICY_INPUTS),
    "entropy_threshold": st.none() | st.floats(-50.0, 50.0),
    "entropy_margin": st.floats(0.0, 100.0),
    "probe_limit": st.booleans(),
    "filmstrip": st.booleans(),
    "perturbation_scale": st.floats(0.001, 10.0),
    "start_sigma_rad": st.floats(0.0, 0.5),
    "servo": st.builds(ServoProfile, kp=st.floats(1.0, 1000.0), kv=st.floats(0.0, 50.0),
                       interpolate=st.booleans()),  # fmt: skip
    "retargeting": st.fixed_dictionaries(
        {},
        optional={"balance_limit": st.none() | st.floats(-0.9, 0.9),
                  "speed_limit": st.none() | st.floats(0.1, 10.0), "lean_axis": st.booleans()},
    ),  # fmt: skip
}


def test_every_field_has_a_generator():
    names = {f.name for f in dataclasses.fields(LiftExperimentConfig)}
    assert names - set(FIELDS) == {"planner"}


@settings(max_examples=150, deadline=None)
@given(changes=st.fixed_dictionaries({}, optional=FIELDS), planner=PLANNER,
       quick=st.booleans())  # fmt: skip
def test_a_valid_configuration_reads_back_equal(changes, planner, quick):
    base_planner = PlannerConfig.quick() if quick else PlannerConfig()
    try:
        config = LiftExperimentConfig(
            **changes, planner=dataclasses.replace(base_planner, **planner)
        )
    except ValueError:
        assume(False)  # a combination the configuration refuses (calibration without runs)
    text = config_to_toml(config)
    assert config_from_toml(text) == config
    assert config_from_toml(text, LiftExperimentConfig.quick()) == config  # every key is written


SCALARS = (
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats()
    | st.text(max_size=6)
)  # fmt: skip
VALUES = SCALARS | st.lists(SCALARS, max_size=3) | st.lists(st.lists(SCALARS, max_size=2),
                                                           max_size=2)  # fmt: skip
TOP_KEYS = [f.name for f in dataclasses.fields(LiftExperimentConfig)] + ["unknown"]
TABLE_KEYS = {
    "planner": [f.name for f in dataclasses.fields(PlannerConfig)],
    "servo": [f.name for f in dataclasses.fields(ServoProfile)],
    "retargeting": [*RETARGETING_HINTS, "lean"],
}


def toml_value(value) -> str:
    """``value`` in TOML (None as the configuration's "none"; every float TOML can hold)."""
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return ("nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
                if math.isinf(value) else repr(value))  # fmt: skip
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


TOP = st.dictionaries(st.sampled_from(TOP_KEYS), VALUES, max_size=4)
TABLES = st.dictionaries(
    st.sampled_from(sorted(TABLE_KEYS)),
    st.sampled_from(sorted({k for keys in TABLE_KEYS.values() for k in keys})).flatmap(
        lambda key: st.dictionaries(st.just(key), VALUES, max_size=1)
    ),
    max_size=2,
)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(top=TOP, tables=TABLES, quick=st.booleans())
def test_any_file_is_a_configuration_or_one_line_naming_its_key(top, tables, quick, tmp_path,
                                                                capsys):  # fmt: skip
    lines = [f"{key} = {toml_value(value)}" for key, value in top.items()
             if key not in TABLE_KEYS]  # fmt: skip
    for table, body in tables.items():
        lines += [f"[{table}]", *(f"{k} = {toml_value(v)}" for k, v in body.items())]
    path = tmp_path / "c.toml"
    path.write_text("\n".join(lines) + "\n")
    code = main(["lift", *(["--quick"] if quick else []), "--config", str(path), "--print-config"])
    out, err = capsys.readouterr()
    assert code in (0, 2), err
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("npimitate: error: --config "), err
        assert "Traceback" not in err and "internal" not in err
        return
    # what was accepted prints as a file that reads back to the same configuration
    base = LiftExperimentConfig.quick() if quick else LiftExperimentConfig()
    assert config_from_toml(out) == config_from_toml(path.read_text(), base)


@pytest.mark.parametrize(
    ("line", "words"),
    [("seed = -1", "seed: expected an integer 0-4294967295"),
     ("seed = 4294967296", "seed: expected an integer 0-4294967295"),
     ("latent_dim = 0", "latent_dim: expected an integer 1-8"),
     ("nuts_chains = -3", "nuts_chains"), ("nuts_chains = 99999999999999", "nuts_chains"),
     ('entropy_threshold = "abc"', "entropy_threshold"), ("entropy_threshold = nan",
                                                          "entropy_threshold"),
     ("train_masses_kg = [true, false]", "train_masses_kg[0]: expected a number"),
     ("train_masses_kg = [[0.0], [1.0]]", "train_masses_kg[0]: expected a number"),
     ('train_masses_kg = ["a", "b"]', "train_masses_kg[0]: expected a number"),
     ("compare_mass_kg = 1e9", "compare_mass_kg: expected a finite mass 0-5 kg"),
     ("sweep_masses_kg = [" + ", ".join(["0.5"] * 201) + "]", "sweep_masses_kg: expected 1-200"),
     ('[planner]\ntime_limit_s = "abc"', "planner.time_limit_s"),
     ("[planner]\ntime_limit_s = [1, 2]", "planner.time_limit_s"),
     ("[planner]\nmap_steps = 1e400", "planner.map_steps")],
)  # fmt: skip
def test_a_file_gets_the_options_bounds(line, words, tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(line + "\n")
    assert main(["lift", "--config", str(path), "--print-config"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and str(path) in err, err


def test_a_policy_noise_number_reads_back(tmp_path, capsys):
    path = tmp_path / "q.toml"
    assert main(["lift", "--quick", "--print-config"]) == 0
    path.write_text(capsys.readouterr().out)
    assert main(["lift", "--config", str(path), "--print-config"]) == 0
    assert config_from_toml(capsys.readouterr().out) == LiftExperimentConfig.quick()
    path.write_text("policy_noise = 0.05\n")
    assert main(["lift", "--config", str(path), "--print-config"]) == 0
    assert config_from_toml(capsys.readouterr().out).policy_noise == 0.05


def test_every_retargeting_key_reads_back():
    config = LiftExperimentConfig(
        retargeting={"balance_limit": 0.0, "speed_limit": None, "lean_axis": False}
    )
    assert config_from_toml(config_to_toml(config)) == config


def printed(argv, capsys) -> str:
    assert main([*argv, "--print-config"]) == 0
    return capsys.readouterr().out


def test_every_experiment_command_reads_the_same_configuration(tmp_path, capsys):
    """``plan``, ``fit-policy`` and ``evaluate`` read lift's configuration: the same defaults,
    ``--quick`` and file, and options of lift's names setting the same fields."""
    from plan_folders import write_fake_plan

    assert printed(["plan", "--mass", "0"], capsys) == printed(["lift"], capsys)
    assert printed(["plan", "--mass", "0", "--quick"], capsys) == printed(["lift", "--quick"],
                                                                         capsys)  # fmt: skip
    settings_file = tmp_path / "run.toml"
    settings_file.write_text("seed = 7\nnuts_samples = 50\nplan_attempts = 2\n")
    lift = printed(["lift", "--config", str(settings_file)], capsys)
    assert "nuts_samples = 50" in lift and "seed = 7" in lift
    assert printed(["plan", "--mass", "0", "--config", str(settings_file)], capsys) == lift
    # an option given overrides the file, as lift's do
    again = printed(["plan", "--mass", "0", "--config", str(settings_file), "--plan-attempts",
                     "4", "--max-trials", "9"], capsys)  # fmt: skip
    assert "plan_attempts = 4" in again and "max_trials = 9" in again
    # on plan folders: the plans' demonstration and seed, and the file's other settings
    plan = write_fake_plan(tmp_path / "plan")
    for command in ("fit-policy", "evaluate"):
        argv = [command, "--plan", str(plan), "--config", str(settings_file), "--policy-noise",
                "0.05", "--out", str(tmp_path / "out")]  # fmt: skip
        text = printed(argv, capsys)
        assert 'demo = "synthetic"' in text and "seed = 0" in text
        assert "nuts_samples = 50" in text and "policy_noise = 0.05" in text
        reread = tmp_path / f"{command}.toml"
        reread.write_text(text)
        assert printed(["lift", "--config", str(reread)], capsys) == text  # lift reads it back


def test_a_seed_the_plans_contradict_is_refused(tmp_path, capsys):
    from plan_folders import write_fake_plan

    plan = write_fake_plan(tmp_path / "plan")
    argv = ["fit-policy", "--plan", str(plan), "--seed", "3", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--seed" in err[0] and "plan.json" in err[0]
