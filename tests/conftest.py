"""Shared test configuration: CPU only, float64, seeded, and the path to the shared mocap files."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# One string hash seed for every process started from here (pytest-xdist's workers, the
# notebooks' kernels, the CLI's subprocesses), so that they reuse each other's compiled programs
# (npimitate.runtime); the process that reads this file keeps its own.
os.environ.setdefault("PYTHONHASHSEED", "0")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import npimitate  # noqa: E402

npimitate.configure()  # 64-bit floats, the XLA flags and the compilation cache

REPO = Path(__file__).resolve().parents[1]
MOCAP_DIR = REPO.parent / "shared" / "mocap"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def mocap_dir() -> Path:
    """The shared motion-capture folder; tests that need it skip where it is absent."""
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"shared mocap folder not found at ../shared/mocap (looked in {MOCAP_DIR})")
    return MOCAP_DIR


@pytest.fixture
def render():
    """``npimitate.sim.render`` with an offscreen OpenGL context made; skips where none can be."""
    module = pytest.importorskip("npimitate.sim.render")
    try:
        module.offscreen_gl()
    except RuntimeError as err:
        pytest.skip(str(err))
    return module


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden", action="store_true",
        help="rewrite the golden files (tests/app/golden) from the current code, not check them",
    )  # fmt: skip


LONGEST_FIRST = ("tests/test_notebooks.py",)
"""Test files whose tests take minutes each: collected first, so that parallel workers start
them first and the run does not end waiting on one of them started last."""


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: not item.nodeid.startswith(LONGEST_FIRST))  # a stable sort
