"""Frozen dataclasses as JAX pytrees whose structure includes their class.

Kernels, GP posteriors, the sensor-dynamics model and the latent space are frozen dataclasses
passed to jitted functions as pytrees. ``jax.tree_util.register_dataclass`` would register them,
but in jax/jaxlib 0.10.2 the tree structures it builds compare *equal* across classes that have
the same number of data fields and equal static fields, while their hashes differ. A jit cache
that finds an entry by hash and confirms it by equality then confuses two such classes whenever
their hashes land in the same slot, which depends on where the classes sit in memory: in some
processes, not in others, a call with the second class runs the program traced for the first.
Seen here: a ``SquaredExponential`` program run for a ``Matern32`` kernel with the same leaf
shapes, which fits and predicts with the wrong covariance and raises no error.

``pytree_dataclass`` registers a dataclass with ``register_pytree_with_keys``, whose structures
compare the node's class. Fields with ``metadata={"static": True}`` are part of the structure
(auxiliary data), as with ``register_dataclass``; the others are children, with attribute key
paths.
"""

from __future__ import annotations

import dataclasses

import jax


def pytree_dataclass(cls: type) -> type:
    """Register the dataclass ``cls`` as a pytree (a class decorator); returns ``cls``.

    Unflattening sets the fields directly, without calling ``__init__``, so transformations may
    rebuild an instance from tracers or placeholder leaves.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"pytree_dataclass needs a dataclass; got {cls.__name__}")
    fields = dataclasses.fields(cls)  # all, ``init=False`` ones too: unflatten sets each
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    keys = tuple(jax.tree_util.GetAttrKey(name) for name in data)

    def flatten_with_keys(obj):
        children = [(key, getattr(obj, name)) for key, name in zip(keys, data, strict=True)]
        return children, tuple(getattr(obj, name) for name in meta)

    def flatten(obj):
        return [getattr(obj, name) for name in data], tuple(getattr(obj, name) for name in meta)

    def unflatten(aux, children):
        obj = object.__new__(cls)
        for name, value in zip(data, children, strict=True):
            object.__setattr__(obj, name, value)
        for name, value in zip(meta, aux, strict=True):
            object.__setattr__(obj, name, value)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls
