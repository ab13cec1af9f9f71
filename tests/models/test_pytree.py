"""Pytree dataclasses: a tree structure names its class, so jit never runs one class's program
for another's instance; static fields are structure, the rest are leaves with attribute paths."""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from npimitate.models import kernels as K
from npimitate.models.dynamics import SensorDynamics
from npimitate.models.gp import GPPosterior
from npimitate.models.pytree import pytree_dataclass
from npimitate.models.sparse_gp import SparsePosterior

LS = np.ones(3)

# Every kernel class, built with leaves of the same shapes wherever their fields allow it.
KERNELS = {
    "se": K.SquaredExponential(1.0, LS),
    "matern32": K.Matern32(1.0, LS),
    "matern52": K.Matern52(1.0, LS),
    "rq": K.RationalQuadratic(1.0, LS, 1.0),
    "constant": K.Constant(1.0),
    "white": K.White(1.0),
    "sum": K.SquaredExponential(1.0, LS) + K.Matern32(1.0, LS),
    "product": K.SquaredExponential(1.0, LS) * K.Matern32(1.0, LS),
}


@pytest.mark.parametrize("a, b", list(itertools.combinations(KERNELS, 2)))
def test_kernel_classes_have_distinct_tree_structures(a, b):
    # jax.tree_util.register_dataclass (jaxlib 0.10.2) made SE, Matern 3/2 and Matern 5/2 (and
    # Sum and Product) compare equal, so a jit cache could run one kernel's program for another.
    ta, tb = (jax.tree_util.tree_structure(KERNELS[k]) for k in (a, b))
    assert ta != tb


def test_posterior_classes_have_distinct_tree_structures():
    kernel, arr = K.SquaredExponential(1.0, LS), jnp.ones((4, 3))
    gp = GPPosterior(kernel, 0.1, arr, 0.0, arr, arr)
    sparse = SparsePosterior(kernel, 0.1, arr, arr, arr, arr)
    assert jax.tree_util.tree_structure(gp) != jax.tree_util.tree_structure(sparse)


def test_static_fields_are_structure_and_the_rest_are_leaves_with_attribute_paths():
    @pytree_dataclass
    @dataclasses.dataclass(frozen=True)
    class Box:
        a: object
        b: object
        tag: str = dataclasses.field(default="x", metadata={"static": True})

    box = Box(1.0, np.arange(3.0), "y")
    paths, treedef = jax.tree_util.tree_flatten_with_path(box)
    assert [jax.tree_util.keystr(p) for p, _ in paths] == [".a", ".b"]
    assert treedef != jax.tree_util.tree_structure(Box(1.0, np.arange(3.0), "z"))
    assert treedef == jax.tree_util.tree_structure(Box(2.0, np.zeros(3), "y"))
    doubled = jax.tree_util.tree_map(lambda v: 2 * v, box)
    assert isinstance(doubled, Box) and doubled.tag == "y" and doubled.a == 2.0
    np.testing.assert_allclose(
        jax.vmap(lambda b: b.a * b.b)(Box(np.ones(3), np.arange(3.0))), [0, 1, 2]
    )


def test_fields_outside_init_survive_a_round_trip():
    @pytree_dataclass
    @dataclasses.dataclass(frozen=True)
    class Scaled:
        x: object
        double: object = dataclasses.field(init=False)
        tag: str = dataclasses.field(init=False, default="s", metadata={"static": True})

        def __post_init__(self):
            object.__setattr__(self, "double", 2 * self.x)

    leaves, treedef = jax.tree_util.tree_flatten(Scaled(1.5))
    assert leaves == [1.5, 3.0]
    again = jax.tree_util.tree_unflatten(treedef, [4.0, 5.0])
    assert (again.x, again.double, again.tag) == (4.0, 5.0, "s")


def test_sensor_dynamics_kernel_name_is_part_of_the_structure():
    leaves = [jnp.zeros(1)] * 11
    se, m32 = SensorDynamics(*leaves, kernel="se"), SensorDynamics(*leaves, kernel="matern32")
    assert jax.tree_util.tree_structure(se) != jax.tree_util.tree_structure(m32)
    assert (
        jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(m32), leaves).kernel == "matern32"
    )


def test_pytree_dataclass_refuses_a_class_that_is_not_a_dataclass():
    with pytest.raises(TypeError, match="needs a dataclass; got Plain"):

        @pytree_dataclass
        class Plain:
            pass
