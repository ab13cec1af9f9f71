"""One compiled program per model call signature, reused across calls with new data.

A model's ``(args, kwargs)`` are split into *dynamic* leaves (arrays and Python floats: traced,
so new values of the same shapes reuse the program) and *static* leaves (everything else: ints,
booleans, strings, callables; part of the cache key, described by ``hashable``). ``map_estimate``
and ``fit_plan_posterior`` both key their compiled programs this way, in a ``ProgramCache`` that
keeps the most recently used few.
"""

from __future__ import annotations

import collections
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np


def is_dynamic(leaf) -> bool:
    """Arrays and floats are traced; booleans (and everything else) are static."""
    if isinstance(leaf, bool | np.bool_):
        return False
    return isinstance(leaf, np.ndarray | jax.Array | float | np.floating)


def hashable(x):
    """``x`` as a cache-key entry that says what it is: a value with its own equality (numbers,
    strings, tuples, frozen dataclasses, classes) as itself; a function by its code and what its
    closure holds (``optax.adam(0.01)`` made twice keys the same); another object by its type and
    attributes (``Trace_ELBO()`` made twice keys the same). What cannot be described so (a
    closure nested deeper than a few levels) is keyed by the object itself, which the key then
    holds, so the entry cannot outlive it.

    Raises:
        TypeError: ``x`` is unhashable and cannot be described.
    """
    try:
        return _described(x, 0)
    except TypeError:
        hash(x)
        return ("itself", x)


def _described(x, depth: int):
    if depth > 6:
        raise TypeError(f"no description of {type(x).__name__}: nested too deep")
    if isinstance(x, tuple):
        return ("tuple", tuple(_described(v, depth + 1) for v in x))
    if isinstance(x, list):
        return ("list", tuple(_described(v, depth + 1) for v in x))
    if isinstance(x, dict):
        return ("dict", tuple(sorted((str(k), _described(v, depth + 1)) for k, v in x.items())))
    if isinstance(x, np.ndarray | jax.Array):
        return ("array", x.shape, str(x.dtype), np.asarray(x).tobytes())
    if isinstance(x, types.FunctionType):
        cells = tuple(_cell(c, depth + 1) for c in x.__closure__ or ())
        return ("function", x.__module__, x.__qualname__, x.__code__, cells)
    if hasattr(x, "__dict__") and not isinstance(x, type | types.ModuleType):
        if type(x).__hash__ is object.__hash__ or not _hashes(x):
            return ("object", type(x).__qualname__, _described(vars(x), depth + 1))
    hash(x)
    return (type(x).__name__, x)


def _cell(cell, depth: int):
    try:
        contents = cell.cell_contents
    except ValueError:  # a cell not yet filled (a function that refers to itself)
        return ("empty",)
    return _described(contents, depth)


def _hashes(x) -> bool:
    try:
        hash(x)
    except TypeError:
        return False
    return True


def require_x64() -> None:
    """Refuse to compute in 32-bit floats, which the GP algebra here cannot stand (a Cholesky
    factor of a kernel matrix fails or loses every digit): ``npimitate.configure()`` switches
    JAX to 64-bit floats."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "npimitate needs JAX's 64-bit floats: call npimitate.configure() before the first "
            "JAX computation"
        )


class ProgramCache:
    """Compiled programs by key, the ``maxsize`` most recently used kept (least recent dropped)."""

    def __init__(self, maxsize: int = 32):
        self.maxsize = maxsize
        self._entries: collections.OrderedDict = collections.OrderedDict()

    def get(self, key):
        """The program under ``key``, or None; a hit becomes the most recently used."""
        if key not in self._entries:
            return None
        self._entries.move_to_end(key)
        return self._entries[key]

    def put(self, key, program) -> None:
        self._entries[key] = program
        self._entries.move_to_end(key)
        while len(self._entries) > self.maxsize:
            self._entries.popitem(last=False)

    def clear(self) -> None:
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


@dataclass(frozen=True)
class CallSignature:
    """``(args, kwargs)`` split into traced and static leaves.

    Attributes:
        treedef: the pytree structure of ``(args, kwargs)``.
        dyn_mask: per leaf, whether it is traced.
        dynamic: the traced leaves, as JAX arrays.
        static: the static leaves.
    """

    treedef: object
    dyn_mask: tuple[bool, ...]
    dynamic: list
    static: list

    @classmethod
    def of(cls, args: tuple, kwargs: dict) -> CallSignature:
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        mask = tuple(is_dynamic(leaf) for leaf in leaves)
        return cls(
            treedef=treedef,
            dyn_mask=mask,
            dynamic=[jnp.asarray(leaf) for leaf, d in zip(leaves, mask, strict=True) if d],
            static=[leaf for leaf, d in zip(leaves, mask, strict=True) if not d],
        )

    def key(self) -> tuple:
        """The static part of a cache key: structure, which leaves are traced, static values,
        and the traced leaves' shapes and dtypes: ``jax.jit`` would compile once per shape by
        itself, but what is built beside the program (an autoguide's structure, taken from its
        first call) holds the shapes it was built for."""
        shapes = tuple((tuple(d.shape), str(d.dtype)) for d in self.dynamic)
        return (self.treedef, self.dyn_mask, tuple(hashable(s) for s in self.static), shapes)

    def rebuilder(self) -> Callable[[Sequence], tuple[tuple, dict]]:
        """``dynamic leaves -> (args, kwargs)``, with this signature's static leaves."""
        treedef, mask, static = self.treedef, self.dyn_mask, list(self.static)

        def rebuild(dynamic):
            it_dyn, it_static = iter(dynamic), iter(static)
            leaves = [next(it_dyn) if d else next(it_static) for d in mask]
            return jax.tree_util.tree_unflatten(treedef, leaves)

        return rebuild
