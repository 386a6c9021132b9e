"""The trainer's persistent compilation cache (d2ac_jax/compile_cache.py, ``--compile-cache``)."""

import os

import jax
import pytest

from d2ac_jax import compile_cache
from test_cli import NO_TB, TINY, cli

# One chunk after the warm-up; a batch size no other test uses, so that nothing this process
# compiled before serves the run's programs from memory.
SHORT = TINY + NO_TB + ["--total-steps", 600, "--seeds", 1]


def entries(path):
    return os.listdir(path) if os.path.isdir(path) else []


def test_default_dir_follows_xdg():
    assert compile_cache.default_dir({"XDG_CACHE_HOME": "/c"}) == os.path.join("/c", "d2ac_jax", "xla")
    assert compile_cache.default_dir({}) == os.path.join(os.path.expanduser("~"), ".cache", "d2ac_jax", "xla")


def test_resolve():
    assert compile_cache.resolve("none") is None and compile_cache.resolve("None") is None
    assert compile_cache.resolve("") is None
    assert compile_cache.resolve("rel/dir") == os.path.abspath("rel/dir")
    assert compile_cache.resolve(None, "/jax/given") == "/jax/given"  # JAX_COMPILATION_CACHE_DIR wins
    assert compile_cache.resolve(None, None) == compile_cache.default_dir()


def test_unwritable_dir_is_a_note_and_no_cache(tmp_path):
    plain = tmp_path / "plain"
    plain.write_text("a file")
    notes = []
    before = {k: getattr(jax.config, k) for k in compile_cache._KEYS}
    with compile_cache.persistent_cache(str(plain / "xla"), note=notes.append) as used:
        assert used is None and not jax.config.jax_enable_compilation_cache
    assert len(notes) == 1 and notes[0].startswith("note: --compile-cache ") and "Not a directory" in notes[0]
    assert {k: getattr(jax.config, k) for k in compile_cache._KEYS} == before  # put back


def test_a_run_fills_the_named_cache(tmp_path):
    cache = tmp_path / "xla"
    before = jax.config.jax_compilation_cache_dir
    rc, err = cli(SHORT + ["--set", "batch_size=20", "--compile-cache", cache, "--out", tmp_path / "run"])
    assert rc == 0, err
    # The chunk program is the largest entry (hundreds of kB); the small ones are cached too.
    sizes = sorted(os.path.getsize(cache / f) for f in entries(cache))
    assert len(sizes) >= 3 and sizes[-1] > 100_000, sizes
    assert jax.config.jax_compilation_cache_dir == before  # the process's own setting is back


@pytest.mark.slow  # 12 s on 2 cores; the named-cache test above covers the flag's parsing too
def test_none_writes_no_cache(tmp_path, monkeypatch):
    """``none`` overrides both the default directory and one JAX was given (JAX_COMPILATION_CACHE_DIR)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    given = tmp_path / "given"
    given.mkdir()
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(given))
    try:
        rc, err = cli(SHORT + ["--set", "batch_size=28", "--compile-cache", "none", "--out", tmp_path / "run"])
    finally:
        jax.config.update("jax_compilation_cache_dir", old)
    assert rc == 0, err
    assert entries(given) == [] and entries(tmp_path / "xdg") == []


@pytest.mark.slow  # 22 s; test_unwritable_dir_is_a_note_and_no_cache has the logic
def test_unwritable_cache_does_not_stop_a_run(tmp_path):
    plain = tmp_path / "plain"
    plain.write_text("a file")
    rc, err = cli(SHORT + ["--set", "batch_size=20", "--compile-cache", plain / "xla", "--out", tmp_path / "run"])
    assert rc == 0, err
    assert [line for line in err.splitlines() if line.startswith("note: --compile-cache")], err


def test_dry_run_makes_no_cache_dir(tmp_path):
    cache = tmp_path / "xla"
    rc, err = cli(SHORT + ["--compile-cache", cache, "--out", tmp_path / "run", "--dry-run"])
    assert rc == 0, err
    assert not cache.exists()
