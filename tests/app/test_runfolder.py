from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from npimitate.io.runfolder import (
    MANIFEST,
    RunFolderError,
    atomic_path,
    open_run_folder,
    require_complete,
    write_json,
)


def test_a_complete_run_has_a_manifest_of_its_files(tmp_path):
    run = tmp_path / "run"
    with open_run_folder(run, command="npimitate test") as staging:
        assert not run.exists()  # nothing appears before the run is complete
        write_json(staging / "report.json", {"x": 1})
        (staging / "sub").mkdir()
        (staging / "sub" / "a.txt").write_text("abc")
    manifest = json.loads((run / MANIFEST).read_text())
    assert manifest["status"] == "complete" and manifest["command"] == "npimitate test"
    files = {f["path"]: f for f in manifest["files"]}
    assert set(files) == {"report.json", "sub/a.txt"}
    assert files["sub/a.txt"]["bytes"] == 3
    assert files["sub/a.txt"]["sha256"] == hashlib.sha256(b"abc").hexdigest()
    require_complete(run)
    require_complete(run / "sub")  # a folder inside a complete run is complete
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # the lock went with the writer


def test_a_refused_writer_leaves_no_lock_file(tmp_path):
    run = tmp_path / "run"
    with open_run_folder(run) as staging:
        (staging / "a.txt").write_text("a")
    with pytest.raises(RunFolderError), open_run_folder(run):
        pass
    with pytest.raises(RuntimeError), open_run_folder(tmp_path / "other"):
        raise RuntimeError("failed")
    assert not list(tmp_path.glob(".*.lock"))


def _complete_run(tmp_path):
    run = tmp_path / "run"
    with open_run_folder(run) as staging:
        (staging / "sub").mkdir()
        (staging / "sub" / "a.json").write_text('{"demo": "synthetic"}')
        (staging / "b.txt").write_text("b")
    return run


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda run: (run / "sub" / "a.json").write_text('{"demo": "other"}'), "differs"),
        (lambda run: (run / "sub" / "a.json").write_text('{"demo": "synthetiX"}'), "differs"),
        (lambda run: (run / "sub" / "a.json").unlink(), "is missing"),
        (lambda run: (run / "sub" / "new.nc").write_text("x"), "not in the run's manifest"),
    ],
)
def test_a_file_changed_after_the_run_is_refused_by_name(tmp_path, edit, words):
    run = _complete_run(tmp_path)
    edit(run)
    for folder in (run, run / "sub"):
        with pytest.raises(RunFolderError, match=words) as refused:
            require_complete(folder, "--plan")
        assert "sub/" in str(refused.value) and str(refused.value).startswith("--plan: ")


def test_a_change_outside_the_folder_read_does_not_refuse_it(tmp_path):
    run = _complete_run(tmp_path)
    (run / "b.txt").write_text("changed")
    require_complete(run / "sub")
    with pytest.raises(RunFolderError, match="b.txt differs"):
        require_complete(run)


def test_a_manifest_of_another_schema_is_refused(tmp_path):
    run = _complete_run(tmp_path)
    record = json.loads((run / MANIFEST).read_text())
    (run / MANIFEST).write_text(json.dumps({**record, "schema": "npimitate.run/0"}))
    with pytest.raises(RunFolderError, match="schema"):
        require_complete(run)


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    import errno
    import pathlib

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_text", full)
    with pytest.raises(OSError) as error:
        write_json(tmp_path / "report.json", {"x": 1})
    assert error.value.filename == str(tmp_path / "report.json")
    assert not list(tmp_path.iterdir())  # no temporary file left


def test_existing_folder_with_files_is_refused_and_force_replaces_it_whole(tmp_path):
    run = tmp_path / "run"
    with open_run_folder(run) as staging:
        (staging / "old.json").write_text("{}")
    with pytest.raises(RunFolderError, match="--force"), open_run_folder(run):
        pass
    assert (run / "old.json").exists()  # nothing lost
    with open_run_folder(run, force=True) as staging:
        (staging / "new.json").write_text("{}")
    assert sorted(p.name for p in run.iterdir()) == ["new.json", MANIFEST]  # no old file left


def test_a_failed_run_leaves_the_old_folder_and_a_staging_folder_marked_failed(tmp_path):
    run = tmp_path / "run"
    with open_run_folder(run) as staging:
        (staging / "report.json").write_text('{"seed": 0}')
    with pytest.raises(RuntimeError), open_run_folder(run, force=True) as staging:
        (staging / "report.json").write_text('{"seed": 1}')
        raise RuntimeError("planning failed")
    assert json.loads((run / "report.json").read_text()) == {"seed": 0}
    manifest = json.loads((staging / MANIFEST).read_text())
    assert manifest["status"] == "failed" and manifest["error"] == "planning failed"
    with pytest.raises(RunFolderError, match="says 'failed'"):
        require_complete(staging)


def test_an_interrupted_run_leaves_its_files_marked_interrupted(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt), open_run_folder(run) as staging:
        (staging / "demo.json").write_text("{}")
        raise KeyboardInterrupt
    assert not run.exists()
    manifest = json.loads((staging / MANIFEST).read_text())
    assert manifest["status"] == "interrupted"
    with pytest.raises(RunFolderError, match="says 'interrupted'"):
        require_complete(staging)


def test_a_run_that_wrote_nothing_leaves_nothing(tmp_path):
    with pytest.raises(ValueError), open_run_folder(tmp_path / "run"):
        raise ValueError("bad input")
    assert list(tmp_path.iterdir()) == []  # no staging folder, no lock file


def test_a_folder_without_a_manifest_is_not_complete(tmp_path):
    (tmp_path / "bare").mkdir()
    with pytest.raises(RunFolderError, match="not a complete run folder"):
        require_complete(tmp_path / "bare", "--plan")


def test_a_file_in_place_of_the_folder_and_the_current_folder_are_errors(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(RunFolderError, match="not a folder"), open_run_folder(tmp_path / "f"):
        pass
    with pytest.raises(RunFolderError, match="current folder"), open_run_folder(""):
        pass


def test_an_out_that_cannot_be_created_is_refused_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunFolderError, match="cannot create"):
        with open_run_folder(tmp_path / "file" / "sub" / "run"):
            raise AssertionError("the body must not run")


WRITER = textwrap.dedent(
    """
    import sys, time
    from npimitate.io.runfolder import open_run_folder
    with open_run_folder(sys.argv[1]) as staging:
        (staging / "part.txt").write_text("x")
        print("writing", flush=True)
        time.sleep(60)
    """
)


def _start_writer(folder):
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(folder)],
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert writer.stdout.readline().strip() == "writing"
    writer.stdout.close()
    return writer


def test_a_second_writer_is_refused_with_the_first_ones_process(tmp_path):
    run = tmp_path / "run"
    first = _start_writer(run)
    try:
        with pytest.raises(RunFolderError, match=f"being written by process {first.pid}"):
            with open_run_folder(run):
                pass
    finally:
        first.kill()
        first.wait()


def test_a_killed_writer_leaves_no_run_and_its_leftovers_are_removed(tmp_path):
    run = tmp_path / "run"
    writer = _start_writer(run)
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    assert not run.exists()
    leftovers = [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    assert len(leftovers) == 1
    with pytest.raises(RunFolderError, match="not a complete run folder"):
        require_complete(leftovers[0])
    deadline = time.time() + 5
    with open_run_folder(run) as staging:  # the lock died with the writer
        (staging / "a.txt").write_text("a")
        assert time.time() < deadline
    assert not leftovers[0].exists()


def test_interrupted_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "a.json"
    write_json(target, {"x": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text('{"x": ')
        raise RuntimeError("interrupted")
    assert json.loads(target.read_text()) == {"x": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_json_converts_numpy_and_non_finite(tmp_path):
    path = write_json(tmp_path / "r.json", {"a": np.arange(3), "b": np.float32(0.5), "c": np.nan})
    assert json.loads(path.read_text()) == {"a": [0, 1, 2], "b": 0.5, "c": None}
