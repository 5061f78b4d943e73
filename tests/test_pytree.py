"""Pytree structures name their class (graspjax/_pytree.py).

With ``jax.tree_util.register_dataclass`` (JAX 0.10.2) a Box's and an Ellipsoid's structures
compared equal, and jit's dispatch cache, on a hash collision, ran the box's program for an
ellipsoid: the CI flake of test_objects/test_clearance on 2026-12-25 returned the box's face
normals as the ellipsoid's gradient.
"""

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax as gj
from graspjax import _pytree


def _dummy(cls):
    """An instance with a float leaf per data field and ``None`` per static field."""
    fields = [f for f in dataclasses.fields(cls) if f.init]
    kw = {f.name: (None if f.metadata.get("static", False) else 0.0) for f in fields}
    return cls(**kw)


def test_every_graspjax_pytree_class_is_registered_here():
    import graspjax.optimize.problem  # noqa: F401  (imports every module with such a class)

    names = {cls.__name__ for cls in _pytree.REGISTERED}
    assert {"Cylinder", "Sphere", "Box", "Ellipsoid", "Mesh", "HandModel", "MJCFHand", "GraspProblem"} <= names


def test_structures_of_different_classes_are_unequal():
    import graspjax.optimize.problem  # noqa: F401

    structures = {cls: jax.tree_util.tree_structure(_dummy(cls)) for cls in _pytree.REGISTERED}
    for (a, sa), (b, sb) in itertools.combinations(structures.items(), 2):
        assert sa != sb, (a.__name__, b.__name__)
    # the pair that collided: same leaf count, same shapes
    box, ell = gj.box((0.01, 0.02, 0.03)), gj.ellipsoid((0.03, 0.012, 0.02))
    assert jax.tree_util.tree_structure(box) != jax.tree_util.tree_structure(ell)
    assert jax.tree_util.tree_structure(box) == jax.tree_util.tree_structure(gj.box((0.1, 0.2, 0.3)))


def test_flatten_unflatten_round_trip_and_key_paths():
    obj = gj.ellipsoid((0.03, 0.012, 0.02), position=(0.1, 0.0, 0.05), orientation=(0.3, -0.7, 1.1))
    leaves, treedef = jax.tree_util.tree_flatten(obj)
    back = jax.tree_util.tree_unflatten(treedef, leaves)
    assert type(back) is gj.Ellipsoid
    for f in dataclasses.fields(obj):
        np.testing.assert_array_equal(np.asarray(getattr(back, f.name)), np.asarray(getattr(obj, f.name)))
    paths = [jax.tree_util.keystr(k) for k, _ in jax.tree_util.tree_flatten_with_path(obj)[0]]
    assert paths == [".semi_axes", ".position", ".rotation", ".mass"]
    # static fields travel in the structure: a Mesh's source is not a leaf
    static = [f.name for f in dataclasses.fields(gj.model.objects.Mesh) if f.metadata.get("static")]
    assert static == ["source"]
    mesh_like = _dummy(gj.model.objects.Mesh)
    assert len(jax.tree_util.tree_leaves(mesh_like)) == len(dataclasses.fields(mesh_like)) - 1


def test_one_jitted_function_alternating_box_and_ellipsoid_gives_each_its_own_answer():
    f = jax.jit(jax.vmap(jax.grad(gj.signed_distance, argnums=1), in_axes=(None, 0)))
    angles = (0.3, -0.7, 1.1)
    box = gj.box((0.01, 0.02, 0.03), orientation=angles)
    ell = gj.ellipsoid((0.03, 0.012, 0.02), orientation=angles)
    p = jnp.array([[0.05, 0.01, 0.0], [0.0, 0.04, 0.02], [-0.02, 0.0, 0.05]])
    # the reference: a separate jitted function per object (its own dispatch cache)
    want = {id(o): np.asarray(jax.jit(jax.vmap(jax.grad(gj.signed_distance, argnums=1), in_axes=(None, 0)))(o, p))
            for o in (box, ell)}
    assert not np.allclose(want[id(box)], want[id(ell)])
    for _ in range(20):
        for o in (box, ell):
            np.testing.assert_allclose(np.asarray(f(o, p)), want[id(o)], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", ["cylinder", "sphere", "box", "ellipsoid"])
def test_jit_of_an_object_pytree_traces_once_per_class(name):
    make = {"cylinder": lambda s: gj.cylinder(0.02 * s, 0.15), "sphere": lambda s: gj.sphere(0.02 * s),
            "box": lambda s: gj.box((0.01 * s, 0.02, 0.03)), "ellipsoid": lambda s: gj.ellipsoid((0.03 * s, 0.012, 0.02))}[name]
    traces = []

    @jax.jit
    def g(o):
        traces.append(type(o).__name__)
        return gj.signed_distance(o, jnp.array([0.1, 0.0, 0.0]))

    a, b = g(make(1.0)), g(make(1.5))
    assert traces == [type(make(1.0)).__name__]  # same class, same shapes: one trace
    assert float(a) != float(b)
