"""The README's library examples run as written (docs that cannot rot)."""
import pathlib
import re

import numpy as np
import pytest

import graspjax

from helpers import FD_STEP

README = pathlib.Path(__file__).parents[1] / "README.md"

# tolerances, float64 [N, N m] unless named
_ATOL_EQUILIBRIUM = 1e-9  # G f = -w: the README's GFO forces hold the weight
_FLOOR_SLACK_N = 1e-9  # [N] F* >= the lateral-contact floor (docs/model.md §5), up to rounding
_RTOL_LINEAR = 1e-6  # dF*/dmass against F* / m: F* is linear in the weight
_DF_DMU_SLACK = 1e-12  # [N per unit μ] dF*/dμ <= 0, up to rounding
_FD_RTOL = 1e-5  # the README's contact-coordinate derivative against central differences, relative


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def ns():
    """The README's python blocks, executed once in order in one namespace."""
    blocks = _python_blocks()
    assert len(blocks) >= 2, "README lost its python examples"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    return namespace


def test_readme_uses_only_the_public_api():
    used = set(re.findall(r"\bgj\.(\w+)", "\n".join(_python_blocks())))
    assert used and used <= set(graspjax.__all__), sorted(used - set(graspjax.__all__))


def test_readme_grasp_analysis(ns):
    G, w_ext, gfo = np.asarray(ns["G"]), np.asarray(ns["w_ext"]), ns["gfo"]
    assert G.shape == (6, 15) and np.linalg.matrix_rank(G) == 6
    assert ns["eps"] > 0
    assert int(gfo.status) == int(graspjax.GFOStatus.CONVERGED)
    np.testing.assert_allclose(G @ np.asarray(gfo.f), -w_ext, atol=_ATOL_EQUILIBRIUM)  # the forces hold the weight
    weight = float(np.linalg.norm(w_ext[:3]))
    assert float(ns["F"]) >= weight / (0.8 * np.sqrt(5.0)) - _FLOOR_SLACK_N  # docs/model.md §5: the lateral-contact floor


def test_readme_gradients_are_right(ns):
    jnp, F_and_grad, h_phi = ns["jnp"], ns["F_and_grad"], ns["h_phi"]
    F = float(ns["F"])
    np.testing.assert_allclose(float(ns["dF_dmass"]), F / 0.2, rtol=_RTOL_LINEAR)  # F* is linear in the weight
    assert float(ns["dF_dmu"]) <= _DF_DMU_SLACK  # more friction never needs more force
    assert float(ns["F_next"]) < F  # the README's downhill step lowers F*
    # the derivative along a random direction of the contact coordinates against central differences
    direction = jnp.asarray(np.random.default_rng(0).normal(size=h_phi.shape))
    eps = FD_STEP
    plus, minus = (float(F_and_grad(h_phi + s * eps * direction, 0.2, 0.8)[0][0]) for s in (1.0, -1.0))
    fd = (plus - minus) / (2 * eps)
    analytic = float(jnp.sum(ns["dF_dcoords"] * direction))
    assert abs(fd) > 1e-3  # the contacts do matter here
    assert abs(analytic - fd) <= _FD_RTOL * abs(fd)
