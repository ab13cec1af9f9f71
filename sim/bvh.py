"""BVH motion capture: a strict reader and a writer (forward kinematics of the human skeleton:
``npimitate.sim.bvh_kinematics``).

A BVH file has a ``HIERARCHY`` section (a tree of joints, each with an ``OFFSET`` from its parent
and a ``CHANNELS`` line naming its degrees of freedom in the order their values appear) and a
``MOTION`` section (``Frames:``, ``Frame Time:``, then one line of numbers per frame).

The reader accepts any order of the six channel names, CRLF / LF / mixed line endings, and any
length unit (``BVHMotion.unit_scale`` converts to metres, guessed from the skeleton's height unless
given). A joint's rotation channels compose in the order listed: for ``Zrotation Xrotation
Yrotation`` the local rotation is ``Rz @ Rx @ Ry`` (intrinsic), the usual BVH convention. A joint
with position channels takes them as its translation from the parent (they replace its OFFSET);
the files in the wild write the offset into those channels.

Every problem with a file raises :class:`BVHError` (a ``ValueError``) naming the file and the line.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from npimitate.sim.bvh_kinematics import guess_unit_scale

CHANNEL_NAMES: tuple[str, ...] = (
    "Xposition",
    "Yposition",
    "Zposition",
    "Xrotation",
    "Yrotation",
    "Zrotation",
)



class BVHError(ValueError):
    """A malformed BVH file; the message names the file and the line."""

    def __init__(self, message: str, *, source: str = "<string>", line: int | None = None):
        where = f"{source}, line {line}" if line is not None else source
        super().__init__(f"{where}: {message}")
        self.source = source
        self.line = line


@dataclass(frozen=True)
class BVHMotion:
    """A parsed BVH file (read-only arrays).

    Attributes:
        source: file name (or ``"<string>"``) used in messages.
        names: ``(J,)`` joint names in file order; end sites are named ``"<parent>_end"``.
        parents: ``(J,)`` parent index of each joint, -1 for the root.
        offsets: ``(J, 3)`` rest offsets from the parent, in file units.
        channels: per joint, the tuple of its channel names (empty for end sites).
        frame_time: seconds between frames.
        values: ``(F, C)`` channel values per frame, C the total channel count, degrees for
            rotations and file units for positions.
        unit_scale: metres per file unit.
    """

    source: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    values: np.ndarray
    unit_scale: float

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) * self.frame_time

    def index(self, name: str) -> int:
        return self.names.index(name)

    def with_frames(self, frames: slice | np.ndarray) -> BVHMotion:
        """The same skeleton with a subset of frames ``values[frames]``."""
        return BVHMotion(
            self.source,
            self.names,
            self.parents,
            self.offsets,
            self.channels,
            self.frame_time,
            _readonly(self.values[frames]),
            self.unit_scale,
        )


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class _Tokens:
    """Whitespace tokens of the hierarchy with their 1-based line numbers."""

    def __init__(self, lines: list[str], source: str):
        self.items: list[tuple[str, int]] = []
        self.source = source
        self.pos = 0
        self.last_line = max(len(lines), 1)
        for number, line in enumerate(lines, start=1):
            for tok in line.split():
                self.items.append((tok, number))

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise BVHError(
                f"file ends early, expected {what}", source=self.source, line=self.last_line
            )
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok != word:
            raise BVHError(f"expected {word!r}, found {tok!r}", source=self.source, line=line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise BVHError(
                f"{what} is not a number: {tok!r}", source=self.source, line=line
            ) from None
        if not math.isfinite(value):
            raise BVHError(f"{what} is not finite: {tok!r}", source=self.source, line=line)
        return value


MAX_FRAMES = 20_000
"""Most frames a file may hold (166 s at 120 Hz): longer recordings are cut before reading."""
MAX_DEPTH = 64
"""Deepest joint nesting of a hierarchy (a human skeleton: under 10)."""
MAX_JOINTS = 512
MAX_FILE_BYTES = 256 << 20  # 20,000 frames of 512 joints' channels, in short numbers
MAX_CHANNEL_VALUE = 1e5
"""Largest channel value: 278 turns in degrees, or a kilometre in centimetres."""
FRAME_TIME_RANGE = (1e-4, 1.0)
"""Seconds between frames a recording may have (10 kHz .. 1 Hz)."""


def parse_bvh(text: str, *, source: str = "<string>", unit_scale: float | None = None) -> BVHMotion:
    """Parse BVH ``text``; ``unit_scale`` (metres per file unit) is guessed when None.

    Files beyond ``MAX_FRAMES``, ``MAX_DEPTH``, ``MAX_JOINTS`` or ``FRAME_TIME_RANGE`` are refused
    (``BVHError`` naming the limit)."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    if motion_line is None:
        raise BVHError("no MOTION section", source=source, line=len(lines))
    tokens = _Tokens(lines[:motion_line], source)
    tokens.expect("HIERARCHY")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[tuple[str, ...]] = []

    def read_joint(parent: int, is_end: bool, name: str, depth: int = 0) -> None:
        index = len(names)
        if depth > MAX_DEPTH or index >= MAX_JOINTS:
            _, line = tokens.items[min(tokens.pos, len(tokens.items) - 1)]
            limit = f"nested deeper than {MAX_DEPTH}" if depth > MAX_DEPTH else (
                f"more than {MAX_JOINTS} joints"
            )
            raise BVHError(f"hierarchy {limit}", source=source, line=line)
        names.append(name)
        parents.append(parent)
        tokens.expect("{")
        tokens.expect("OFFSET")
        offsets.append(tuple(tokens.number(f"OFFSET of {name}") for _ in range(3)))
        if is_end:
            channels.append(())
            tokens.expect("}")
            return
        tokens.expect("CHANNELS")
        count_tok, count_line = tokens.next("channel count")
        if not count_tok.isdigit() or not 0 < int(count_tok) <= 6:
            raise BVHError(
                f"bad channel count {count_tok!r} for {name}", source=source, line=count_line
            )
        chans = []
        for _ in range(int(count_tok)):
            chan, line = tokens.next("channel name")
            if chan not in CHANNEL_NAMES:
                raise BVHError(f"unknown channel {chan!r} for {name}", source=source, line=line)
            if chan in chans:
                raise BVHError(f"channel {chan!r} repeated for {name}", source=source, line=line)
            chans.append(chan)
        channels.append(tuple(chans))
        while True:
            tok, line = tokens.next("JOINT, End Site or '}'")
            if tok == "}":
                break
            if tok == "JOINT":
                child, _ = tokens.next("joint name")
                read_joint(index, False, child, depth + 1)
            elif tok == "End":
                tokens.expect("Site")
                read_joint(index, True, f"{name}_end", depth + 1)
            else:
                raise BVHError(
                    f"expected JOINT, End Site or '}}', found {tok!r}", source=source, line=line
                )

    tokens.expect("ROOT")
    root, _ = tokens.next("root name")
    read_joint(-1, False, root)
    if tokens.pos != len(tokens.items):
        tok, line = tokens.items[tokens.pos]
        raise BVHError(f"unexpected {tok!r} after the hierarchy", source=source, line=line)
    if len(set(names)) != len(names):
        raise BVHError("joint names are not unique", source=source, line=motion_line)

    frames, frame_time, first_data = _read_motion_header(lines, motion_line, source)
    n_channels = sum(len(c) for c in channels)
    data_lines = [
        (i, ln) for i, ln in enumerate(lines[first_data:], start=first_data + 1) if ln.strip()
    ]
    if len(data_lines) < frames:
        raise BVHError(
            f"truncated: {frames} frames declared, {len(data_lines)} present",
            source=source,
            line=len(lines),
        )
    if len(data_lines) > frames:
        raise BVHError(
            f"{len(data_lines)} frame lines present, {frames} declared",
            source=source,
            line=data_lines[frames][0],
        )
    values = np.empty((frames, n_channels))
    for row, (number, line) in enumerate(data_lines):
        parts = line.split()
        if len(parts) != n_channels:
            raise BVHError(
                f"frame {row} has {len(parts)} values, expected {n_channels}",
                source=source,
                line=number,
            )
        try:
            values[row] = [float(p) for p in parts]
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise BVHError(
                f"frame {row}: non-numeric value {bad!r}", source=source, line=number
            ) from None
        if not np.all(np.isfinite(values[row])):
            raise BVHError(f"frame {row}: non-finite value", source=source, line=number)
        if np.any(np.abs(values[row]) > MAX_CHANNEL_VALUE):
            worst = parts[int(np.argmax(np.abs(values[row])))]
            message = f"frame {row}: value {worst} is beyond +-{MAX_CHANNEL_VALUE:g}"
            raise BVHError(message, source=source, line=number)

    if unit_scale is not None and not (unit_scale > 0 and math.isfinite(unit_scale)):
        raise ValueError(f"unit_scale: expected a positive number, got {unit_scale}")
    parents_arr = np.array(parents, dtype=np.int64)
    parents_arr.setflags(write=False)
    motion = BVHMotion(
        source=source,
        names=tuple(names),
        parents=parents_arr,
        offsets=_readonly(np.array(offsets, dtype=np.float64).reshape(-1, 3)),
        channels=tuple(channels),
        frame_time=frame_time,
        values=_readonly(values),
        unit_scale=1.0 if unit_scale is None else float(unit_scale),
    )
    if unit_scale is None:
        motion = replace(motion, unit_scale=guess_unit_scale(motion))
    return motion


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_motion_header(lines: list[str], motion_line: int, source: str) -> tuple[int, float, int]:
    """Parse ``Frames:`` and ``Frame Time:``; returns (frames, frame_time, index of first data)."""
    header = [(i, ln.strip()) for i, ln in enumerate(lines) if i > motion_line and ln.strip()]
    if len(header) < 2:
        raise BVHError(
            "MOTION section lacks 'Frames:' and 'Frame Time:'", source=source, line=len(lines)
        )
    (i_frames, frames_ln), (i_time, time_ln) = header[0], header[1]
    if not frames_ln.startswith("Frames:"):
        raise BVHError(
            f"expected 'Frames:', found {frames_ln[:40]!r}", source=source, line=i_frames + 1
        )
    count = frames_ln[len("Frames:") :].strip()
    if not count.isdigit():
        raise BVHError(
            f"frame count is not a whole number: {count!r}", source=source, line=i_frames + 1
        )
    frames = int(count)
    if frames == 0:
        raise BVHError("zero frames", source=source, line=i_frames + 1)
    if frames > MAX_FRAMES:
        raise BVHError(
            f"{frames} frames: more than the {MAX_FRAMES} a recording may hold; cut it first",
            source=source, line=i_frames + 1,
        )  # fmt: skip
    if not time_ln.startswith("Frame Time:"):
        raise BVHError(
            f"expected 'Frame Time:', found {time_ln[:40]!r}", source=source, line=i_time + 1
        )
    try:
        frame_time = float(time_ln[len("Frame Time:") :].strip())
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BVHError(
            f"frame time must be a positive number, got {time_ln!r}", source=source, line=i_time + 1
        )
    low, high = FRAME_TIME_RANGE
    if not low <= frame_time <= high:
        raise BVHError(
            f"frame time {frame_time:g} s is outside {low:g}-{high:g} s", source=source,
            line=i_time + 1,
        )  # fmt: skip
    return frames, frame_time, i_time + 1


def read_bvh(path: str | os.PathLike, *, unit_scale: float | None = None) -> BVHMotion:
    """Read a BVH file (see :func:`parse_bvh`)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"BVH file not found: {path}")
    if not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise BVHError(f"{kind}, not a BVH file", source=str(path))
    with open(path, "rb") as handle:  # at most the bytes MAX_FRAMES frames could take
        raw = handle.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise BVHError(f"larger than {MAX_FILE_BYTES >> 20} MiB", source=str(path))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise BVHError("not a text file (invalid UTF-8)", source=path.name, line=line) from None
    return parse_bvh(text, source=path.name, unit_scale=unit_scale)


def format_bvh(motion: BVHMotion, *, decimals: int = 6) -> str:
    """Write ``motion`` back as BVH text (LF line endings)."""
    children: dict[int, list[int]] = {i: [] for i in range(len(motion.names))}
    for i, p in enumerate(motion.parents):
        if p >= 0:
            children[int(p)].append(i)
    out = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        pad = "  " * depth
        off = " ".join(f"{v:.{decimals}f}" for v in motion.offsets[i])
        if not motion.channels[i]:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {off}", f"{pad}}}"])
            return
        head = "ROOT" if motion.parents[i] < 0 else "JOINT"
        out.extend([f"{pad}{head} {motion.names[i]}", f"{pad}{{", f"{pad}  OFFSET {off}"])
        chans = " ".join(motion.channels[i])
        out.append(f"{pad}  CHANNELS {len(motion.channels[i])} {chans}")
        for c in children[i]:
            emit(c, depth + 1)
        out.append(f"{pad}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time:.8f}"]
    out += [" ".join(f"{v:.{decimals}f}" for v in row) for row in motion.values]
    return "\n".join(out) + "\n"
