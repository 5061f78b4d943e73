"""Regression tests for the two jaxlib bugs graspjax/_xla_flags.py works around: the LAPACK deadlock
and YNNPACK's wrong results for large vmapped batches (jax-ml/jax#39103)."""
import os
import subprocess
import sys
import textwrap

import pytest

PROGRAM = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import graspjax as gj, jax.numpy as jnp, numpy as np
    hand, obj = gj.dlr_hit2(), gj.cylinder(0.02, 0.15)
    rng = np.random.default_rng(0)
    q = jnp.asarray(rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), (256, 15)))
    w = jnp.asarray(np.concatenate([rng.uniform(-0.1, 0.1, (256, 3)), rng.uniform(-3, 3, (256, 3))], 1))

    @jax.jit
    def evaluate(q, w):  # a determinant and QR factorizations in one program: hung without the flag
        p = gj.fingertip_positions(hand, q, w)
        R = gj.contact_frames(gj.model.surfaces.surface_normal(obj, p))
        G = gj.grasp_matrix(p, None, obj.position, frames=R)
        J = gj.hand_jacobian(hand, q, w, R, p)
        return gj.manipulability(J), gj.grasp.contacts.hand_object_jacobian(G, J)

    for _ in range(40):
        jax.block_until_ready(evaluate(q, w))
    print("done")
    """
)


def test_jitted_linear_algebra_does_not_deadlock():
    env = {**os.environ, "XLA_FLAGS": ""}  # graspjax itself must set the flag
    out = subprocess.run([sys.executable, "-c", PROGRAM], capture_output=True, text=True, timeout=240, env=env)
    assert out.returncode == 0 and "done" in out.stdout, out.stderr[-2000:]


def test_importing_after_backend_start_warns():
    program = "import jax; jax.devices(); import warnings; warnings.simplefilter('error'); import graspjax"
    out = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "XLA_FLAGS": ""})
    assert out.returncode != 0 and "could not set" in out.stderr


YNN_PROGRAM = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import graspjax, jax.numpy as jnp

    # jax-ml/jax#39103: a vmapped matrix-vector product followed by a reduction, on more than
    # 16384 rows. With jaxlib 0.10.2's YNNPACK fusions the last row's value comes out wrong
    # (267911424 instead of 268435456); exact in float64 without them.
    i = jnp.arange(16385, dtype=jnp.float64)
    x = jnp.stack((i, jnp.zeros_like(i), jnp.zeros_like(i)), axis=1)
    f = jax.jit(jax.vmap(lambda row: jnp.sum((jnp.eye(3) @ row) ** 2)))
    print(repr(float(f(x)[-1])))
    """
)


def test_large_vmapped_batches_are_exact():
    env = {**os.environ, "XLA_FLAGS": ""}  # graspjax itself must set the flag
    out = subprocess.run([sys.executable, "-c", YNN_PROGRAM], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout.strip()) == 16384.0**2


@pytest.mark.parametrize(
    "user_flags, kept, added",
    [
        ("--xla_cpu_enable_concurrency_optimized_scheduler=true", "scheduler=true", "ynn_fusion_type="),
        ("--xla_cpu_experimental_ynn_fusion_type=-reduce", "ynn_fusion_type=-reduce", "scheduler=false"),
    ],
)
def test_a_user_choice_is_kept(user_flags, kept, added):
    program = "import os, graspjax; print(os.environ['XLA_FLAGS'])"
    out = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "XLA_FLAGS": user_flags})
    flags = out.stdout.split()
    assert flags[0] == user_flags and len(flags) == 2, flags  # the user's flag untouched, the other one added
    assert flags[0].endswith(kept) and flags[1].endswith(added), flags


def test_flags_are_looked_up_in_jaxlib_before_they_are_added():
    # XLA aborts on an unknown flag: graspjax adds the YNNPACK flag only if jaxlib's libraries hold
    # its name. This jaxlib (0.10.x) knows both flags; a made-up name is not found.
    from graspjax import _xla_flags

    assert _xla_flags._jaxlib_knows(_xla_flags.SCHEDULER_FLAG)
    assert _xla_flags._jaxlib_knows(_xla_flags.YNN_FLAG)
    assert not _xla_flags._jaxlib_knows("xla_cpu_graspjax_no_such_flag")
    assert f"--{_xla_flags.YNN_FLAG}=" in _xla_flags.wanted_flags()
