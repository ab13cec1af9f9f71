"""Bad input and faults: every user error is one line with status 2, nothing half-written passes
for complete, and the schemas of the files the project reads back hold under fuzzing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import text_mutations
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plan_folders import ORIGIN, mark_complete, write_fake_plan

from npimitate.cli import main
from npimitate.io.provenance import check_plan_summary
from npimitate.io.runfolder import MANIFEST_SCHEMA
from npimitate.sim.bvh import MAX_DEPTH, BVHError, format_bvh, parse_bvh
from npimitate.sim.synthetic_teacher import synthetic_lift


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and not err.startswith("\n"), err
    assert lines[0].startswith("npimitate: error: "), lines[0]
    return lines[0]


def bvh_text(frames: int = 40, frame_time: str = "0.033333", moving: bool = True) -> str:
    """A short recording in the synthetic lift's skeleton (or the same pose held)."""
    motion = synthetic_lift(0)
    text = format_bvh(motion.with_frames(slice(0, frames)))
    head, _, data = text.partition("Frame Time:")
    rows = data.strip().splitlines()[1:]
    if not moving:
        rows = [rows[0]] * len(rows)
    return f"{head}Frame Time: {frame_time}\n" + "\n".join(rows) + "\n"


# -- numbers on the command line ------------------------------------------------------------


@pytest.mark.parametrize("seed", ["-1", "18446744073709551616", "4294967296", "x"])
def test_a_seed_out_of_range_names_the_option(seed, tmp_path, capsys):
    assert main(["demo", "--seed", seed, "--out", str(tmp_path / "o")]) == 2
    assert "--seed" in one_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("masses", ["0,,0.5", ",", "0,-1", "a", "nan"])
def test_a_bad_mass_list_names_the_option(masses, capsys):
    assert main(["lift", "--sweep-masses", masses, "--print-config"]) == 2
    assert "--sweep-masses" in one_line(capsys)


def test_a_bad_compare_mass_names_the_option_the_user_typed(capsys):
    assert main(["lift", "--compare-mass", "-1", "--print-config"]) == 2
    message = one_line(capsys)
    assert "--compare-mass" in message and "compare_mass_kg" not in message


def test_an_empty_out_is_not_the_current_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--demo", "synthetic", "--out", ""]) == 2
    assert "--out" in one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_an_out_that_cannot_be_made_is_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    started = time.perf_counter()
    assert main(["lift", "--out", str(tmp_path / "file" / "run")]) == 2
    assert "--out" in one_line(capsys)
    assert time.perf_counter() - started < 5.0  # refused before the teacher is even loaded


@pytest.mark.parametrize("grid", ["1000000", "2"])
def test_hold_map_grid_is_bounded(grid, tmp_path, capsys):
    assert main(["hold-map", "--grid", grid, "--out", str(tmp_path / "o")]) == 2
    assert "--grid" in one_line(capsys)


# -- recordings -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("frame_time", "words"), [("1e300", "outside"), ("1e-300", "outside"), ("0", "positive")]
)
def test_impossible_frame_times_are_named(frame_time, words, tmp_path, capsys):
    path = tmp_path / "clip.bvh"
    path.write_text(bvh_text(frame_time=frame_time))
    assert main(["demo", "--demo", str(path), "--out", str(tmp_path / "o")]) == 2
    message = one_line(capsys)
    assert "clip.bvh" in message and "frame time" in message and words in message


def test_a_very_deep_hierarchy_is_refused_without_recursing(capsys, tmp_path):
    depth = 5000
    channels = "CHANNELS 3 Zrotation Xrotation Yrotation"
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", channels]
    for i in range(1, depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", channels]
    lines += ["}"] * depth + ["MOTION", "Frames: 1", "Frame Time: 0.1", " ".join(["0"] * 3 * depth)]
    with pytest.raises(BVHError, match=f"deeper than {MAX_DEPTH}"):
        parse_bvh("\n".join(lines), source="deep.bvh")
    path = tmp_path / "deep.bvh"
    path.write_text("\n".join(lines))
    assert main(["demo", "--demo", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "deeper than" in one_line(capsys)


def test_too_many_frames_are_refused_from_the_header(tmp_path, capsys):
    path = tmp_path / "long.bvh"
    text = bvh_text(frames=2)
    path.write_text(text.replace("Frames: 2", "Frames: 100000"))
    assert main(["demo", "--demo", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "100000 frames" in one_line(capsys)


@pytest.mark.parametrize("value", ["1e300", "-2e5"])
def test_a_joint_value_beyond_the_bound_is_refused_with_its_line(value, tmp_path, capsys):
    path = tmp_path / "huge.bvh"
    lines = bvh_text(frames=3).splitlines()
    parts = lines[-2].split()
    parts[4] = value  # a rotation of the second frame
    lines[-2] = " ".join(parts)
    path.write_text("\n".join(lines) + "\n")
    assert main(["demo", "--demo", str(path), "--out", str(tmp_path / "o")]) == 2
    message = one_line(capsys)
    assert f"line {len(lines) - 1}" in message and value in message and "beyond" in message


@pytest.mark.parametrize("kind", ["folder", "fifo", "device"])
def test_a_demo_that_is_not_a_regular_file_says_what_it_is(kind, tmp_path, capsys):
    from npimitate.sim.bvh import read_bvh

    path = {"folder": tmp_path, "fifo": tmp_path / "pipe", "device": Path("/dev/null")}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    assert main(["demo", "--demo", str(path), "--out", str(tmp_path / "o")]) == 2
    message = one_line(capsys)
    assert str(path) in message
    assert ("folder" if kind == "folder" else "not a regular file") in message
    with pytest.raises(BVHError, match="not a BVH file"):
        read_bvh(path)  # the library's reader says the same, and never blocks on a pipe
    assert not list(tmp_path.glob(".*.lock"))


@pytest.mark.parametrize(("frames", "moving", "words"),
                         [(1, True, "frames"), (40, False, "no joint moves")])  # fmt: skip
def test_degenerate_motion_is_refused_with_its_reason(frames, moving, words, tmp_path, capsys):
    path = tmp_path / "still.bvh"
    path.write_text(bvh_text(frames=frames, moving=moving))
    assert main(["demo", "--demo", str(path), "--balance-limit", "none",
                 "--out", str(tmp_path / "o")]) == 2  # fmt: skip
    message = one_line(capsys)
    assert "still.bvh" in message and words in message
    assert not (tmp_path / "o").exists()


def test_a_byte_order_mark_is_read(tmp_path):
    from npimitate.sim.bvh import read_bvh

    path = tmp_path / "bom.bvh"
    path.write_bytes(("\ufeff" + bvh_text(frames=3)).encode("utf-8"))
    assert read_bvh(path).n_frames == 3


# -- files read back --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("record", "key"),
    [([], "object"), (None, "object"), (1.5, "object"), ({"balance": {}}, "balance"),
     ({"seed": "abc"}, "seed"), ({"seed": -1}, "seed"), ({"seed": True}, "seed"),
     ({"demo": 5}, "demo"), ({"robot": {"servo_kp": -1, "servo_kv": 2}}, "robot"),
     ({"pace": {"speed_limit_rad_s": "fast"}}, "pace")],
)  # fmt: skip
def test_a_bad_plan_json_names_the_file_and_the_key(record, key, tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    if isinstance(record, dict):  # one key wrong in an otherwise good summary
        record = {**json.loads((plan / "plan.json").read_text()), **record}
    (plan / "plan.json").write_text(json.dumps(record))
    mark_complete(plan)  # run.json rewritten too: the summary's own checks refuse it
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    message = one_line(capsys)
    assert "plan.json" in message and key in message
    assert not (tmp_path / "o").exists()


def test_a_plan_json_holding_nan_is_refused(tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    (plan / "plan.json").write_text('{"seed": NaN}')
    mark_complete(plan)
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "plan.json" in one_line(capsys)


def test_a_plan_nc_with_a_nan_mass_is_refused(tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    with xr.open_dataset(plan / "plan.nc", engine="h5netcdf") as ds:
        ds = ds.load()
    ds.attrs["mass_kg"] = float("nan")
    (plan / "plan.nc").unlink()
    ds.to_netcdf(plan / "plan.nc", engine="h5netcdf")
    mark_complete(plan)
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "mass_kg" in one_line(capsys)


def test_a_plan_folder_without_plan_json_is_refused(tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    (plan / "plan.json").unlink()
    assert main(["evaluate", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "plan.json is missing" in one_line(capsys)  # the manifest lists it
    mark_complete(plan)
    assert main(["evaluate", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "no plan.json" in one_line(capsys)


def test_plans_of_different_seeds_are_refused_by_fit_policy(tmp_path, capsys):
    a = write_fake_plan(tmp_path / "a", origin=ORIGIN)
    b = write_fake_plan(tmp_path / "b", mass_kg=1.0, origin={**ORIGIN, "seed": 1})
    argv = ["fit-policy", "--plan", str(a), "--plan", str(b), "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    message = one_line(capsys)
    assert "seeds" in message and "--plan" in message


def test_a_plan_in_a_run_that_was_cut_short_is_refused(tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    (plan / "run.json").unlink()
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "not a complete run folder" in one_line(capsys)
    mark_complete(plan)
    (plan / "run.json").write_text(json.dumps({"schema": MANIFEST_SCHEMA, "status": "interrupted"}))
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "interrupted" in one_line(capsys)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(st.text(max_size=6), children, max_size=3),
    max_leaves=8,
)  # fmt: skip
KEYS = ("demo", "seed", "balance", "pace", "robot")


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(record=st.dictionaries(st.sampled_from(KEYS), JSON, max_size=5) | JSON)
def test_plan_json_fuzz_is_accepted_or_refused_by_name(tmp_path, record):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(record))
    try:
        checked = check_plan_summary(path)
    except ValueError as err:
        assert str(path) in str(err)
        return
    assert isinstance(checked, dict)
    from npimitate.io.provenance import plan_origin

    plan_origin(tmp_path)  # a record that passes the check is one the origin can be read from


OPTION_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
    st.text(alphabet=",.-0123456789naife ", max_size=12),
)  # fmt: skip


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(option=st.sampled_from(["--seed", "--train-masses", "--compare-mass", "--sweep-masses"]),
       value=OPTION_VALUES)  # fmt: skip
def test_lift_option_fuzz_is_a_configuration_or_one_line(option, value, capsys):
    code = main(["lift", option, value, "--print-config"])
    out, err = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("npimitate: error: ") and option in err
    else:
        assert out.startswith("# npimitate lift configuration")


# -- runs cut short ---------------------------------------------------------------------------


def _start_lift(out: Path) -> subprocess.Popen:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "MPLBACKEND": "Agg"}
    return subprocess.Popen(
        [sys.executable, "-c", "from npimitate.cli import entry; entry()", "lift", "--quick",
         "--demo", "synthetic", "--no-filmstrip", "--out", str(out)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_for_staging(out: Path, process) -> Path:
    """The run's staging folder, once the run has made it (its work has begun)."""
    deadline = time.time() + 240
    while time.time() < deadline:
        staged = list(out.parent.glob(f".{out.name}.partial-*"))
        if staged:
            time.sleep(2.0)  # into the teacher's fit
            return staged[0]
        assert process.poll() is None, process.stderr.read()
        time.sleep(0.2)
    raise AssertionError("the run never began")


@pytest.mark.slow
def test_a_killed_lift_leaves_no_run_and_its_plans_are_refused(tmp_path, capsys):
    out = tmp_path / "run"
    process = _start_lift(out)
    staging = _wait_for_staging(out, process)
    process.send_signal(signal.SIGKILL)
    process.wait()
    process.stderr.close()
    assert not out.exists()
    plans = staging / "plans"
    plans.mkdir(exist_ok=True)
    assert main(["fit-policy", "--plan", str(plans), "--out", str(tmp_path / "o")]) == 2
    assert "not a complete run folder" in one_line(capsys)


@pytest.mark.slow
def test_ctrl_c_during_a_lift_exits_130_and_writes_no_run(tmp_path):
    out = tmp_path / "run"
    process = _start_lift(out)
    staging = _wait_for_staging(out, process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "interrupted" in err and not out.exists()
    if staging.exists():  # what it wrote before the interrupt stays, marked so
        assert json.loads((staging / "run.json").read_text())["status"] == "interrupted"


# -- tampered plan folders --------------------------------------------------------------------


def _tamperable_plan(tmp_path):
    """A complete fake plan folder with every file a plan folder holds."""
    plan = write_fake_plan(tmp_path / "plan")
    xr.Dataset({"actions": (("trial",), [0.0, 1.0])}).to_netcdf(plan / "trials.nc",
                                                                 engine="h5netcdf")  # fmt: skip
    xr.Dataset({"x": (("draw",), [0.0])}).to_netcdf(plan / "plan_posterior.nc", engine="h5netcdf")
    mark_complete(plan)
    return plan


def _set(key, value):
    def edit(plan):
        record = json.loads((plan / "plan.json").read_text())
        record[key] = value
        (plan / "plan.json").write_text(json.dumps(record))
    return edit


def _drop(key):
    def edit(plan):
        record = json.loads((plan / "plan.json").read_text())
        del record[key]
        (plan / "plan.json").write_text(json.dumps(record))
    return edit


def _truncate(name):
    def edit(plan):
        data = (plan / name).read_bytes()
        (plan / name).write_bytes(data[: len(data) // 2])
    return edit


def _flip_byte(name, offset=200):
    def edit(plan):
        data = bytearray((plan / name).read_bytes())
        data[offset] ^= 0xFF  # a corrupted file of the right size: HDF5's object headers
        (plan / name).write_bytes(bytes(data))
    return edit


def _delete(name):
    return lambda plan: (plan / name).unlink()


FIELD_EDITS = {
    "demo another": _set("demo", "pick-up"),
    "demo missing file": _set("demo", "no-such-clip.bvh"),
    "mass as text": _set("mass_kg", "0.0"),
    "negative mass": _set("mass_kg", -1),
    "mass of another plan": _set("mass_kg", 0.5),
    "stable as text": _set("stable", "yes"),
    "stable flipped": _set("stable", False),
    "seed changed": _set("seed", 1),
    "robot changed": _set("robot", {"servo_kp": 600.0, "servo_kv": 6.0}),
    "pace changed": _set("pace", {"speed_limit_rad_s": None, "time_scale": 1.0}),
    "balance changed": _set("balance", {"limit": 0.1, "frames": 2, "max_lean_rad": 0.1}),
    "demo hash changed": _set("demo_sha256", "0" * 64),
    **{f"{key} removed": _drop(key) for key in
       ("mass_kg", "stable", "demo", "demo_sha256", "robot", "seed", "pace", "balance")},
}  # fmt: skip
FILE_EDITS = {
    **{f"{name} truncated": _truncate(name)
       for name in ("plan.nc", "trials.nc", "plan_posterior.nc", "plan.json")},
    **{f"{name} corrupted": _flip_byte(name) for name in ("plan.nc", "trials.nc")},
    **{f"{name} deleted": _delete(name)
       for name in ("plan.nc", "trials.nc", "plan_posterior.nc", "plan.json")},
    "a file added": lambda plan: (plan / "extra.nc").write_bytes(b"x"),
}  # fmt: skip


@pytest.mark.parametrize("command", ["fit-policy", "evaluate"])
@pytest.mark.parametrize("edit", sorted({**FIELD_EDITS, **FILE_EDITS}))
def test_a_tampered_plan_folder_is_refused_naming_the_file(edit, command, tmp_path, capsys):
    plan = _tamperable_plan(tmp_path)
    {**FIELD_EDITS, **FILE_EDITS}[edit](plan)
    argv = [command, "--plan", str(plan), "--out", str(tmp_path / "o")]
    if command == "evaluate":
        argv += ["--sweep-masses", "0", "--perturbed-runs", "0"]
    assert main(argv) == 2
    message = one_line(capsys)
    assert str(plan) in message and "run.json" in message
    assert not (tmp_path / "o").exists()


# edits that rewrite run.json too: the reader's own checks of plan.json and plan.nc refuse them
FIELD_REFUSALS = {
    "demo missing file": "demo", "mass as text": "mass_kg", "negative mass": "mass_kg",
    "mass of another plan": "mass_kg", "stable as text": "stable", "stable flipped": "stable",
    "demo hash changed": "demo_sha256",
    **{f"{key} removed": key for key in
       ("mass_kg", "stable", "demo", "demo_sha256", "robot", "seed", "pace", "balance")},
}  # fmt: skip


@pytest.mark.parametrize("edit", sorted(FIELD_REFUSALS))
def test_a_plan_json_edited_with_its_manifest_is_refused_by_its_fields(edit, tmp_path, capsys):
    plan = _tamperable_plan(tmp_path)
    FIELD_EDITS[edit](plan)
    mark_complete(plan)
    assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
    message = one_line(capsys)
    assert "plan.json" in message and FIELD_REFUSALS[edit] in message


def test_a_corrupted_plan_nc_of_the_right_size_is_one_line(tmp_path, capsys):
    plan = _tamperable_plan(tmp_path)
    for offset in (64, 200, 300):  # a bad object header, a bad metadata checksum
        _flip_byte("plan.nc", offset)(plan)
        mark_complete(plan)
        assert main(["fit-policy", "--plan", str(plan), "--out", str(tmp_path / "o")]) == 2
        assert "plan.nc is not a readable plan file" in one_line(capsys)  # stderr: one line
        _flip_byte("plan.nc", offset)(plan)  # back as it was


BVH_TOKENS = ["{", "}", "ROOT", "JOINT", "End Site", "OFFSET", "CHANNELS", "MOTION", "Frames:",
              "Frame Time:", "3", "-1", "nan", "1e300", "1e400", "Xrotation", "\x00", "\ufeff",
              "\r\n", "\n", " ", "x", "0.5", ""]  # fmt: skip


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(edits=text_mutations.edits(BVH_TOKENS, ("insert", "replace_word", "drop_line"),
                                  max_size=3, where=100_000))  # fmt: skip
def test_demo_on_a_mutated_recording_is_a_run_or_one_line(edits, tmp_path, capsys):
    text = text_mutations.mutate(bvh_text(frames=12), edits)
    path = tmp_path / "mutated.bvh"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    out = tmp_path / "out"
    code = main(["demo", "--demo", str(path), "--out", str(out), "--force"])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        line = one_line_of(err)
        assert "mutated.bvh" in line or "--demo" in line, line
    else:
        assert (out / "run.json").is_file()


def one_line_of(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("npimitate: error: "), err
    assert "Traceback" not in err and "internal error" not in err
    return lines[0]
