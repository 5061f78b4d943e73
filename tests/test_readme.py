"""The README's library example runs as written (docs that cannot rot)."""
import pathlib
import re

import numpy as np
import pytest


@pytest.fixture(scope="module")
def ns():
    """The README's python blocks, executed once in order in one namespace."""
    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2, "README lost its python examples"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    return namespace


def test_readme_python_example_runs(ns):
    # the example's values are real: a 15 x 15 Jacobian, finite metrics and gradient
    assert ns["J"].shape == (15, 15) and ns["G"].shape == (6, 15)
    assert np.linalg.matrix_rank(np.asarray(ns["G"])) == 6 and ns["eps"] > 0
    assert float(ns["M"]) > 0 and np.all(np.isfinite(ns["dM_dq"]))
    assert bool(np.all(ns["sol"].within_limits))
    np.testing.assert_allclose(ns["p"], ns["p_tip"], atol=1e-12)  # the fingertips are on the surface
    np.testing.assert_allclose(ns["sol"].q, ns["q"], atol=1e-9)


def test_readme_learning_layer_trains_and_its_gradient_matches_finite_differences(ns):
    losses = ns["losses"]
    assert losses[-1] < 0.8 * losses[0]  # optax lowered the mean F* through solve_gfo
    jax, jnp = ns["jax"], ns["jnp"]
    params, gravity = ns["params"], ns["gravity"]
    _, grads = ns["loss_and_grad"](params, gravity)
    # directional derivative along a random parameter direction vs central differences
    leaves, tree = jax.tree_util.tree_flatten(params)
    rng = np.random.default_rng(0)
    direction = jax.tree_util.tree_unflatten(tree, [jnp.asarray(rng.normal(size=x.shape)) for x in leaves])
    analytic = sum(float(jnp.sum(g * d)) for g, d in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(direction)))
    loss = ns["loss_and_grad"]
    eps = 1e-6
    plus = jax.tree_util.tree_map(lambda p, d: p + eps * d, params, direction)
    minus = jax.tree_util.tree_map(lambda p, d: p - eps * d, params, direction)
    fd = (float(loss(plus, gravity)[0]) - float(loss(minus, gravity)[0])) / (2 * eps)
    assert abs(analytic - fd) <= 1e-5 * max(abs(fd), 1e-3)
