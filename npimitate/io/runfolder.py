"""Run folders: complete or clearly not, one writer at a time, never overwritten silently.

A run folder holds the artifacts of one command (``report.json``, figures, netCDF files).
``open_run_folder(out)`` is the only way a command gets one:

- it refuses an existing ``out`` that holds files unless ``force=True``, and checks up front that
  ``out``'s parent can be written;
- it takes an exclusive lock (``.NAME.lock`` beside ``out``), so a second writer is refused with
  the process id of the first;
- the command writes into a staging folder beside ``out`` (``.NAME.partial-PID``). Only when the
  command returns is the manifest ``run.json`` written (``status: "complete"``, the command, its
  start and end, every file with its size and SHA-256) and the staging folder renamed onto
  ``out``; with ``force`` the old folder is replaced as a whole, never mixed with the new files.
- a command that fails or is interrupted leaves ``out`` as it was; its staging folder keeps what
  was written, with ``run.json`` saying ``failed`` or ``interrupted``. A process killed outright
  leaves a staging folder without ``run.json``, which the next writer of ``out`` removes.

``require_complete(folder)`` is what every reader calls: a folder (or the run folder it lies in)
whose ``run.json`` is missing, not of this schema or not ``complete`` is refused in one line, and
so is one whose files differ from those the manifest lists (a file missing, added, or of another
size or SHA-256: a folder edited after it was written). The manifest carries no secret, so it
catches edits and damage, not someone who rewrites ``run.json`` too; the readers of each file
check its own fields as well. Each file is written to a temporary name and renamed into place
(``atomic_path``), never half a file. The lock file goes when the writer is done. Nothing is
pickled.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from npimitate.errors import BadInput

MANIFEST = "run.json"
MANIFEST_SCHEMA = "npimitate.run/1"


class RunFolderError(BadInput):
    """A run folder that cannot be written, or read as complete (a user error: exit 2)."""


def check_run_target(path: str | os.PathLike, force: bool = False) -> None:
    """Refuse a run folder ``path`` that ``open_run_folder`` would refuse, before any work."""
    folder = Path(path)
    if str(folder) in ("", "."):
        raise RunFolderError("--out: expected a folder name, got the current folder")
    if folder.exists():
        if not folder.is_dir():
            raise RunFolderError(f"--out: {folder} exists and is not a folder")
        if any(folder.iterdir()) and not force:
            raise RunFolderError(
                f"--out: run folder {folder} already holds files; choose another --out or pass "
                "--force"
            )
    parent = folder.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RunFolderError(f"--out: cannot create {parent}: {err.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunFolderError(f"--out: {parent} is not writable")


def lock_path(folder: str | os.PathLike) -> Path:
    """The lock file of the run folder ``folder``, beside it; it exists while a writer runs."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.lock"


@contextlib.contextmanager
def _exclusive_lock(folder: Path) -> Iterator[None]:
    """Hold ``lock_path(folder)`` exclusively, and remove it when done. A writer that finds the
    file it locked already removed by the writer before it (another file now at the path) opens
    the path again, so that two writers never hold two files of one name."""
    path = lock_path(folder)
    while True:
        try:
            handle = open(path, "a+")  # noqa: SIM115 (held for the run)
        except OSError as err:
            raise RunFolderError(f"--out: cannot lock {folder}: {err.strerror}") from None
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            raise RunFolderError(
                f"--out: run folder {folder} is being written by {holder}; wait for it or "
                "choose another --out"
            ) from None
        try:
            same = os.fstat(handle.fileno()).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()
    try:
        handle.seek(0)
        handle.truncate()
        handle.write(f"process {os.getpid()}")
        handle.flush()
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        handle.close()


def _remove_stale_staging(folder: Path) -> None:
    """Staging folders of ``folder`` left by killed writers (no manifest): what they hold never
    became a run."""
    for stale in folder.parent.glob(f".{folder.name}.partial-*"):
        if stale.is_dir() and not (stale / MANIFEST).exists():
            shutil.rmtree(stale, ignore_errors=True)


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest_files(folder: str | os.PathLike) -> list[dict]:
    """Every file under ``folder`` but the manifest, as ``run.json`` lists them: ``path``
    (relative, with ``/``), ``bytes`` and ``sha256``, sorted by path."""
    folder = Path(folder)
    return [
        {"path": path.relative_to(folder).as_posix(), "bytes": path.stat().st_size,
         "sha256": file_sha256(path)}  # fmt: skip
        for path in sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST)
    ]


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _write_manifest(staging: Path, command: str, started: str, status: str,
                    error: str | None = None) -> None:  # fmt: skip
    record = {
        "schema": MANIFEST_SCHEMA,
        "status": status,
        "command": command,
        "started": started,
        "finished": _now(),
        "files": manifest_files(staging),
    }
    if error:
        record["error"] = error
    write_json(staging / MANIFEST, record)


@contextlib.contextmanager
def open_run_folder(path: str | os.PathLike, *, force: bool = False,
                    command: str | None = None) -> Iterator[Path]:  # fmt: skip
    """Yield the staging folder of the run folder ``path``; see the module docstring.

    Raises:
        RunFolderError: ``path`` holds files and ``force`` is False, is not a folder, cannot be
            created or written, or another process is writing it.
    """
    folder = Path(path)
    check_run_target(folder, force)
    command = command or " ".join(["npimitate", *sys.argv[1:]])
    with _exclusive_lock(folder):
        check_run_target(folder, force)  # again: the folder may have appeared while we waited
        _remove_stale_staging(folder)
        staging = folder.parent / f".{folder.name}.partial-{os.getpid()}"
        if staging.exists():
            shutil.rmtree(staging)
        try:
            staging.mkdir()
        except OSError as err:
            raise RunFolderError(f"--out: cannot create {staging}: {err.strerror}") from None
        started = _now()
        try:
            yield staging
        except BaseException as err:
            status = "interrupted" if isinstance(err, KeyboardInterrupt) else "failed"
            with contextlib.suppress(OSError):
                _write_manifest(staging, command, started, status, " ".join(str(err).split()))
            if not any(p.name != MANIFEST for p in staging.iterdir()):
                shutil.rmtree(staging, ignore_errors=True)
            raise
        _write_manifest(staging, command, started, "complete")
        old = None
        if folder.exists():
            old = folder.parent / f".{folder.name}.replaced-{os.getpid()}"
            os.replace(folder, old)
        os.replace(staging, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def run_manifest(folder: str | os.PathLike) -> tuple[Path, dict] | None:
    """The manifest of the run folder holding ``folder`` (itself or the nearest folder above it
    with a ``run.json``), as ``(run folder, record)``; None where there is none."""
    here = Path(folder).resolve()
    for candidate in (here, *here.parents):
        path = candidate / MANIFEST
        if path.is_file():
            try:
                record = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
                raise RunFolderError(f"{path}: not a readable run manifest ({err})") from None
            if not isinstance(record, dict):
                raise RunFolderError(f"{path}: not a run manifest (expected a JSON object)")
            return candidate, record
    return None


def require_complete(folder: str | os.PathLike, option: str = "") -> None:
    """Refuse ``folder`` unless the run folder holding it was written to the end and its files
    under ``folder`` are the ones its manifest lists, byte for byte.

    Raises:
        RunFolderError: no ``run.json`` above ``folder``; one of another schema or whose status
            is not ``complete``; or a file under ``folder`` missing, added, or changed since the
            manifest was written (the message names the file and what differs).
    """
    name = f"{option}: " if option else ""
    found = run_manifest(folder)
    if found is None:
        raise RunFolderError(
            f"{name}{folder} is not a complete run folder (no {MANIFEST}: a run that was cut "
            "short, or not a npimitate run)"
        )
    run, record = found
    manifest = run / MANIFEST
    if record.get("schema") != MANIFEST_SCHEMA:
        raise RunFolderError(
            f"{name}{manifest}: schema: expected {MANIFEST_SCHEMA!r}, got {record.get('schema')!r}"
        )
    status = record.get("status")
    if status != "complete":
        raise RunFolderError(
            f"{name}{folder} is not a complete run folder ({manifest} says {status!r})"
        )
    listed = record.get("files")
    if not isinstance(listed, list) or not all(
        isinstance(f, dict) and isinstance(f.get("path"), str) for f in listed
    ):
        raise RunFolderError(f"{name}{manifest}: files: expected a list of files with paths")
    prefix = Path(folder).resolve().relative_to(run).as_posix()
    prefix = "" if prefix == "." else prefix + "/"
    expected = {f["path"]: f for f in listed if f["path"].startswith(prefix)}
    present = {prefix + f["path"]: f for f in manifest_files(run / prefix)}
    for path in sorted(set(expected) | set(present)):
        if path not in present:
            what = "is missing"
        elif path not in expected:
            what = "is not in the run's manifest (added after the run)"
        elif (present[path]["bytes"], present[path]["sha256"]) != (
            expected[path].get("bytes"), expected[path].get("sha256")
        ):
            what = "differs from the file the run wrote (size or SHA-256)"
        else:
            continue
        raise RunFolderError(
            f"{name}{run / path} {what}; {manifest} lists what the run wrote, so the folder "
            "was changed after it was written"
        )


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The caller writes the temporary file by any means (``to_netcdf``, ``savefig``...). If the body
    raises, the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
        )
    except OSError as err:
        raise OSError(err.errno, err.strerror or str(err), str(target)) from err
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp creates owner-only files; results are for other tools and people to read
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        if err.filename:
            raise
        # a full disk or a failing device says so without a path: name the file being written
        raise OSError(err.errno, err.strerror or str(err), str(target)) from err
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
