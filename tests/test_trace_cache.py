"""graspjax._trace_cache: traced programs kept on disk with jax.export (the CLI's MJX check)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from graspjax import _trace_cache


def _fn(xs, y):
    return (jnp.sin(xs[0]) * y + xs[1],)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(_trace_cache, "_directory", tmp_path / "traces")
    return tmp_path / "traces"


def _args(n=3):
    return [jnp.arange(n, dtype=jnp.float64), jnp.ones(n)], jnp.float64(2.0)


def test_off_without_a_directory(monkeypatch):
    monkeypatch.setattr(_trace_cache, "_directory", None)
    assert _trace_cache.exported("f", _fn, _args(), {}) is None


def test_written_once_then_read_and_exact(cache, monkeypatch):
    args = _args()
    exp = _trace_cache.exported("f", _fn, args, {"a": 1})
    files = list(cache.glob("f-*.jaxexport"))
    assert len(files) == 1 and not list(cache.glob(".tmp-*"))
    ref = _fn(*args)[0]
    np.testing.assert_array_equal(exp.call(*args)[0], ref)
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: pytest.fail("traced again"))
    again = _trace_cache.exported("f", _fn, args, {"a": 1})
    np.testing.assert_array_equal(again.call(*args)[0], ref)


def test_the_key_follows_fields_shapes_and_structure(cache):
    base = _trace_cache.key("f", {"a": 1}, _args())
    assert _trace_cache.key("f", {"a": 1}, _args()) == base
    assert _trace_cache.key("f", {"a": 2}, _args()) != base
    assert _trace_cache.key("f", {"a": 1}, _args(4)) != base
    xs, y = _args()
    assert _trace_cache.key("f", {"a": 1}, (tuple(xs), y)) != base
    assert _trace_cache.key("f", {"a": 1}, ([x.astype(jnp.float32) for x in xs], y)) != base


def test_a_damaged_file_is_traced_anew_and_replaced(cache):
    args = _args()
    _trace_cache.exported("f", _fn, args, {})
    (path,) = cache.glob("f-*.jaxexport")
    path.write_bytes(b"not a program")
    exp = _trace_cache.exported("f", _fn, args, {})
    np.testing.assert_array_equal(exp.call(*args)[0], _fn(*args)[0])
    assert path.stat().st_size > 100


def test_an_unwritable_directory_still_returns_the_program(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setattr(_trace_cache, "_directory", blocker / "traces")
    args = _args()
    exp = _trace_cache.exported("f", _fn, args, {})
    np.testing.assert_array_equal(exp.call(*args)[0], _fn(*args)[0])
