"""JAX's persistent compilation cache: where it lives, and turning it on for a run.

With it on, a process that builds the programs an earlier one built (same code, shapes, flags,
JAX and device) loads their executables from the cache directory instead of compiling them
again: on a GPU, tens of seconds of each run's start-up. ``--compile-cache DIR`` of the trainer
(and of ``experiments/brax_sac_curve.py``) names the directory; ``none`` turns the cache off.

Left unnamed, the directory is the one JAX was already given (``JAX_COMPILATION_CACHE_DIR``),
else :func:`default_dir`. The thresholds are lowered to nothing (JAX's defaults skip programs
compiled in under 1 s), so that every program of a run is cached, not only the chunk program.
A directory that cannot be written costs the run its cache, never the run: one ``note:`` line.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from typing import Iterator

__all__ = ["OFF", "default_dir", "resolve", "unwritable", "persistent_cache"]

OFF = "none"  # the flag's value that turns the cache off
# The config keys this module sets, with the values a cache in use gets (every program cached).
_THRESHOLDS = {"jax_persistent_cache_min_compile_time_secs": 0.0, "jax_persistent_cache_min_entry_size_bytes": 0}
_KEYS = ("jax_compilation_cache_dir", "jax_enable_compilation_cache", *_THRESHOLDS)


def default_dir(environ=None) -> str:
    """``$XDG_CACHE_HOME/d2ac_jax/xla``, or ``~/.cache/d2ac_jax/xla`` where that is unset."""
    environ = os.environ if environ is None else environ
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "d2ac_jax", "xla")


def resolve(flag: str | None, configured: str | None = None) -> str | None:
    """The cache directory a run uses, None for none.

    ``flag``: ``--compile-cache``'s value (``none``/empty: off; None: not given); ``configured``:
    the directory JAX already has (``jax.config.jax_compilation_cache_dir``), used when ``flag``
    is None, before :func:`default_dir`.
    """
    if flag is None:
        return configured or default_dir()
    if flag.strip().lower() in (OFF, ""):
        return None
    return os.path.abspath(os.path.expanduser(flag))


def unwritable(path: str) -> str | None:
    """Why ``path`` cannot hold cache entries (it is made if missing), None if it can."""
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        return e.strerror or str(e)
    return None


def _note(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@contextlib.contextmanager
def persistent_cache(flag: str | None, note=_note) -> Iterator[str | None]:
    """JAX's persistent compilation cache as ``flag`` says (see :func:`resolve`) while the block runs.

    Yields the directory in use, None when the cache is off (asked so, or the directory is not
    writable: then ``note`` gets one ``note:`` line and the run goes on without it). JAX's
    settings are put back afterwards, so an in-process caller (a test) keeps its own.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    path = resolve(flag, jax.config.jax_compilation_cache_dir)
    if path is not None:
        why = unwritable(path)
        if why is not None:
            named = "--compile-cache" if flag is not None else "the compile cache"
            note(f"note: {named} {path} is not writable ({why}); compiling without a persistent cache"
                 + ("" if flag is not None else "; --compile-cache DIR names another"))
            path = None
    old = {k: getattr(jax.config, k) for k in _KEYS}
    new = ({"jax_compilation_cache_dir": path, "jax_enable_compilation_cache": True, **_THRESHOLDS}
           if path is not None else {"jax_enable_compilation_cache": False})
    for k, v in new.items():
        jax.config.update(k, v)
    cc.reset_cache()  # JAX opens its cache once per process: at the next compile, from these settings
    try:
        yield path
    finally:
        for k, v in old.items():
            jax.config.update(k, v)
        cc.reset_cache()
