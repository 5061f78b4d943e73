"""The README's library example runs as written (docs that cannot rot)."""
import pathlib
import re

import numpy as np


def test_readme_python_example_runs():
    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    ns: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), ns)  # noqa: S102
    # the example's values are real: a 15 x 15 Jacobian, finite metrics and gradient
    assert ns["J"].shape == (15, 15) and ns["G"].shape == (6, 15)
    assert np.linalg.matrix_rank(np.asarray(ns["G"])) == 6 and ns["eps"] > 0
    assert float(ns["M"]) > 0 and np.all(np.isfinite(ns["dM_dq"]))
    assert bool(np.all(ns["sol"].within_limits))
    np.testing.assert_allclose(ns["p"], ns["p_tip"], atol=1e-12)  # the fingertips are on the surface
    np.testing.assert_allclose(ns["sol"].q, ns["q"], atol=1e-9)
