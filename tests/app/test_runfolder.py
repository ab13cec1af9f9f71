from __future__ import annotations

import json

import numpy as np
import pytest

from npimitate.runfolder import atomic_path, prepare_run_folder, write_json


def test_existing_folder_with_files_is_refused(tmp_path):
    run = tmp_path / "run"
    prepare_run_folder(run)
    (run / "report.json").write_text("{}")
    with pytest.raises(FileExistsError, match="--force"):
        prepare_run_folder(run)
    assert (run / "report.json").read_text() == "{}"  # nothing lost
    assert prepare_run_folder(run, force=True) == run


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


def test_a_file_in_place_of_the_folder_is_an_error(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(NotADirectoryError):
        prepare_run_folder(tmp_path / "f")
