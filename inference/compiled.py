"""One compiled program per model call signature, reused across calls with new data.

A model's ``(args, kwargs)`` are split into *dynamic* leaves (arrays and Python floats: traced,
so new values of the same shapes reuse the program) and *static* leaves (everything else: ints,
booleans, strings, callables; part of the cache key). ``map_estimate`` and
``fit_plan_posterior`` both key their compiled programs this way.
"""

from __future__ import annotations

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
    """``x`` as a cache-key entry: its value if hashable, otherwise its type and identity (so
    the object must be kept alive alongside the cache entry)."""
    try:
        hash(x)
    except TypeError:
        return ("unhashable", type(x).__name__, id(x))
    return (type(x).__name__, x)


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
