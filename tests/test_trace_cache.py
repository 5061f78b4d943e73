"""graspjax.io.trace_cache: traced programs kept on disk with jax.export (the CLI's MJX check)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from graspjax.io import trace_cache as _trace_cache


def _fn(xs, y):
    return (jnp.sin(xs[0]) * y + xs[1],)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    # both module globals restored after the test, whatever set_directory did meanwhile
    monkeypatch.setattr(_trace_cache, "_directory", tmp_path / "traces")
    monkeypatch.setattr(_trace_cache, "_max_bytes", _trace_cache.MAX_BYTES)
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


def _entry_sizes(cache):
    return {p.name: p.stat().st_size for p in cache.glob("*.jaxexport")}


def test_the_directory_is_bounded_least_recently_used_first(cache):
    import os

    args = _args()
    for a in (1, 2):  # two entries, A (a=1) then B (a=2), unbounded so far
        _trace_cache.exported("f", _fn, args, {"a": a})
    name_a, name_b = (_trace_cache.key("f", {"a": a}, args) for a in (1, 2))
    sizes = _entry_sizes(cache)
    assert set(sizes) == {name_a, name_b}
    old = 1_000_000_000  # 2001: both entries long unused, B the older
    os.utime(cache / name_a, (old + 10, old + 10))
    os.utime(cache / name_b, (old, old))
    # reading A marks it used; then room for two entries only: writing C evicts B, the least recently used
    _trace_cache.set_directory(cache, max_bytes=sizes[name_a] + sizes[name_b] + 10)
    _trace_cache.exported("f", _fn, args, {"a": 1})
    assert (cache / name_a).stat().st_mtime > old + 10
    _trace_cache.exported("f", _fn, args, {"a": 3})
    name_c = _trace_cache.key("f", {"a": 3}, args)
    assert set(_entry_sizes(cache)) == {name_a, name_c}
    # a bound below one entry keeps only the entry just written
    _trace_cache.set_directory(cache, max_bytes=0)
    exp = _trace_cache.exported("f", _fn, args, {"a": 4})
    assert set(_entry_sizes(cache)) == {_trace_cache.key("f", {"a": 4}, args)}
    np.testing.assert_array_equal(exp.call(*args)[0], _fn(*args)[0])


def test_prune_removes_stale_temporary_files_only(cache):
    import os

    cache.mkdir(parents=True)
    stale, fresh = cache / ".tmp-stale.jaxexport", cache / ".tmp-fresh.jaxexport"
    stale.write_bytes(b"x")
    fresh.write_bytes(b"x")
    os.utime(stale, (1_000_000_000, 1_000_000_000))
    assert _trace_cache.prune() == [stale]
    assert fresh.exists() and not stale.exists()


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1"])
def test_set_directory_rejects_a_bad_bound(bad, cache):
    saved = (_trace_cache._directory, _trace_cache._max_bytes)
    with pytest.raises(ValueError, match="max_bytes"):
        _trace_cache.set_directory(cache / "other", max_bytes=bad)
    assert (_trace_cache._directory, _trace_cache._max_bytes) == saved
