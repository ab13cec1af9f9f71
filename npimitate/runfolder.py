"""Run folders: never overwritten silently, every file written atomically.

A run folder holds the artifacts of one command (``report.json``, figures, netCDF files). Creating
one that already holds files is refused unless ``force=True``. Each file is written to a temporary
name in the same folder and renamed into place with ``os.replace``, so an interrupted run leaves
either the old file, the new file, or nothing, never half a file. Nothing is pickled.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def prepare_run_folder(path: str | os.PathLike, *, force: bool = False) -> Path:
    """Create ``path`` (and parents) for a new run; refuse a non-empty existing folder.

    Raises:
        FileExistsError: ``path`` exists and holds files, and ``force`` is False.
        NotADirectoryError: ``path`` exists and is not a folder.
    """
    folder = Path(path)
    if folder.exists():
        if not folder.is_dir():
            raise NotADirectoryError(f"run folder {folder} exists and is not a folder")
        if any(folder.iterdir()) and not force:
            raise FileExistsError(
                f"run folder {folder} already holds files; choose another --out or pass --force"
            )
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The caller writes the temporary file by any means (``to_netcdf``, ``savefig``...). If the body
    raises, the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp creates owner-only files; results are for other tools and people to read
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _to_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None  # JSON has no NaN/Infinity; null is what other tools read
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically (NumPy values converted, non-finite -> null)."""
    target = Path(path)
    with atomic_path(target) as tmp:
        tmp.write_text(json.dumps(_to_jsonable(obj), indent=2, allow_nan=False) + "\n")
    return target


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` atomically."""
    target = Path(path)
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return target
