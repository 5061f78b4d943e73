"""Frozen dataclasses as pytrees whose structure names their class.

Why not ``jax.tree_util.register_dataclass``: in JAX 0.10.2 the tree structures of two *different*
classes registered that way compare equal when their field counts and static fields match
(``tree_structure(Box(...)) == tree_structure(Ellipsoid(...))`` is ``True``; their hashes differ).
``jax.jit``'s dispatch cache hashes the structure and then trusts equality, so on a hash-bucket
collision a function traced for a :class:`~graspjax.model.objects.Box` ran for an
:class:`~graspjax.model.objects.Ellipsoid` with the same shapes and returned the box's answer. It
happened in a few per cent of test processes (the hashes depend on the classes' addresses), never
alone. Registering with :func:`jax.tree_util.register_pytree_with_keys` makes the class part of
the structure, so such structures are unequal (``tests/test_pytree.py``).

Fields whose ``metadata`` has ``static=True`` are part of the structure (hashable, compared by
``==``); all other fields are leaves, in declaration order, as with ``register_dataclass``.
"""

from __future__ import annotations

import dataclasses

import jax

REGISTERED: list[type] = []  # every class registered here, in import order (tests/test_pytree.py)


def pytree_dataclass(cls):
    """Register the frozen dataclass ``cls`` as a pytree (class decorator; returns ``cls``)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__}: pytree_dataclass needs a dataclass (apply @dataclasses.dataclass first)")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    keys = tuple(jax.tree_util.GetAttrKey(name) for name in data)

    def flatten(obj):
        return [getattr(obj, name) for name in data], tuple(getattr(obj, name) for name in meta)

    def flatten_with_keys(obj):
        return [(k, getattr(obj, name)) for k, name in zip(keys, data)], tuple(getattr(obj, name) for name in meta)

    def unflatten(aux, children):
        obj = object.__new__(cls)  # no __init__/__post_init__: leaves may be tracers, None or sentinels
        for name, value in zip(data, children):
            object.__setattr__(obj, name, value)
        for name, value in zip(meta, aux):
            object.__setattr__(obj, name, value)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    REGISTERED.append(cls)
    return cls
