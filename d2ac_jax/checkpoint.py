"""Checkpoints of the full training state with orbax.

A checkpoint holds the whole ``TrainState`` of every seed (parameters,
targets, optimiser states, temperature, PRNG keys, env and delay-queue state,
counters and, by default, the replay buffer) plus JSON metadata: the config,
the env-step counter and a structural signature of the state. A run that
evaluates alongside training also saves the evaluation episodes riding at
the time (``riders``), so that a save need not wait for them to end. orbax writes
each step into a temporary directory and renames it when complete, so a crash
mid-write leaves the previous checkpoint intact; only the last ``keep`` are
kept. Next to each step, ``d2ac_checksums.json`` records the size and CRC-32
of every file written, so a damaged checkpoint is refused with a clear message
before orbax reads it (:class:`CheckpointCorrupt`). A save that fails (disk
full, permissions) raises :class:`CheckpointSaveError` and leaves the earlier
checkpoints as they were: orbax removes old steps only after a save commits,
and the failed step's own partial files are removed.
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import os
import re
import shutil
import sys
import zlib
from typing import Any

import jax
import orbax.checkpoint as ocp

__all__ = ["CheckpointCorrupt", "CheckpointError", "CheckpointSaveError", "Checkpointer", "state_signature"]

# 2: the signature hashes key paths (version 1 hashed the treedef's repr, which holds object addresses)
# 3: the env state keeps each run's history_used (DelayQueues), and BPQL's pmf is one-hot at its d
# 4: the delay queues stamp each observation with the newest applied action (stamp, inner_stamp, action_lag)
# 5: the delayed env's info records the inner step (inner_reward, applied_lag, inner_terminal) and in_flight
FORMAT_VERSION = 5
CHECKSUM_FILE = "d2ac_checksums.json"
_ITEMS = ("state", "meta", "riders")


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, or does not fit this run."""


def _quiet_closed_loop_hook(previous):
    """``sys.unraisablehook`` that drops asyncio's "Event loop is closed" from a failed save's late writes.

    When one of orbax's writes fails, orbax closes its event loop while tensorstore still has
    writes in flight; each, completing, calls the loop's ``call_soon_threadsafe`` from C++, which
    raises, and tensorstore reports it as unraisable: a dozen tracebacks around the one-line report.
    """

    def hook(unraisable):
        if isinstance(unraisable.exc_value, RuntimeError) and str(unraisable.exc_value) == "Event loop is closed":
            return
        previous(unraisable)

    hook.d2ac_quiet = True
    return hook


class CheckpointCorrupt(CheckpointError):
    """A checkpoint's files are damaged or unreadable (an older one may still be good)."""


class CheckpointSaveError(CheckpointError):
    """A checkpoint could not be written; ``cause`` says why in a few words."""

    def __init__(self, message: str, cause: str):
        super().__init__(message)
        self.cause = cause


def _cause(e: BaseException) -> str:
    """A short reason for ``e``: the OS error's text, where one is inside, else its first line.

    tensorstore reports a failed write as ``ValueError: ... [os_error_code='27']``.
    """
    if isinstance(e, OSError) and e.strerror:
        return e.strerror + (f": {e.filename}" if e.filename else "")
    code = re.search(r"os_error_code='?(\d+)", str(e))
    if code:
        n = int(code.group(1))
        return f"{os.strerror(n)} ({errno.errorcode.get(n, n)})"
    first = (str(e).strip().splitlines() or [""])[0]
    return f"{type(e).__name__}: {first[:200]}" if first else type(e).__name__


class _FailedSaveNoise(logging.Filter):
    """Drops log records about a failed save's temporary files (the failure is reported as one line).

    orbax's writer threads log each failed write with its traceback (logger ``absl``), and asyncio
    logs, when they are collected, the futures whose errors orbax did not retrieve (``asyncio``).
    """

    def __init__(self, directory: str):
        super().__init__()
        self.marker = os.path.join(directory, "")  # any step's ".orbax-checkpoint-tmp" files under it

    def filter(self, record: logging.LogRecord) -> bool:
        try:
            text = record.getMessage()
        except Exception:
            return True
        return not (record.levelno >= logging.ERROR and self.marker in text and "orbax-checkpoint-tmp" in text)


def state_signature(state: Any) -> str:
    """A hash of the state's leaf paths, shapes and dtypes, the same in every process.

    Not ``str(treedef)``: MJX's data classes keep wrapped NumPy arrays as
    static fields, whose reprs hold memory addresses that change per process.
    """
    leaves, _ = jax.tree_util.tree_flatten_with_path(state)
    desc = ";".join(f"{jax.tree_util.keystr(path)}:{x.shape}:{x.dtype}" for path, x in leaves)
    return hashlib.sha256(desc.encode()).hexdigest()[:16]


def _drop_empty(tree: Any) -> Any:
    """``tree`` with zero-size leaves (e.g. the action history without delays) replaced by None.

    orbax refuses to save arrays of zero size; they carry no data, so they are
    left out and rebuilt from the target structure on restore.
    """
    return jax.tree.map(lambda x: None if x.size == 0 else x, tree)


def _fill_empty(restored: Any, like: Any) -> Any:
    """Puts back the zero-size leaves that :func:`_drop_empty` left out, shaped as in ``like``."""
    import jax.numpy as jnp

    leaves, treedef = jax.tree.flatten(like)
    kept = iter(jax.tree.leaves(restored))
    out = []
    for leaf in leaves:
        if leaf.size == 0:
            sharding = getattr(leaf, "sharding", None)
            out.append(jnp.zeros(leaf.shape, leaf.dtype, device=sharding) if sharding is not None
                       else jnp.zeros(leaf.shape, leaf.dtype))
        else:
            out.append(next(kept))
    return jax.tree.unflatten(treedef, out)


def _restore_target(x: Any) -> jax.ShapeDtypeStruct:
    """Shape, dtype and sharding to restore a leaf into; unsharded leaves go to the default device.

    Without a sharding orbax would reuse the saved one and refuse a checkpoint
    written on another device count (e.g. seeds sharded over 2 devices, resumed on 1).
    """
    s = ocp.utils.to_shape_dtype_struct(x)
    if getattr(s, "sharding", None) is None:
        s = jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=jax.sharding.SingleDeviceSharding(jax.devices()[0]))
    return s


def _uncommitted(tree: Any, like: Any) -> Any:
    """``tree``'s arrays uncommitted, as a compiled program returns them; as they are if ``like`` is sharded.

    Restored arrays are committed to their device. A jitted function called with
    them compiles a program of its own, beside the one for the uncommitted arrays
    that a fresh run's init and chunks return: after every resume, evaluation
    episodes started from the restored parameters compiled twice (once for the
    restored ones, once for the first chunk's). A donated identity compiled from
    the shapes alone returns uncommitted arrays.
    """
    if any(getattr(leaf, "sharding", None) is not None for leaf in jax.tree.leaves(like)):
        return tree  # sharded runs: restored and returned arrays both carry the sweep's sharding
    shapes = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tree)
    return jax.jit(lambda t: t, donate_argnums=0).lower(shapes).compile()(tree)


def _file_checksums(step_dir: str) -> dict[str, list[int]]:
    """``relative path -> [size, crc32]`` of every file of the step's items."""
    out = {}
    for item in _ITEMS:
        for root, _, files in os.walk(os.path.join(step_dir, item)):
            for name in files:
                path = os.path.join(root, name)
                crc = 0
                with open(path, "rb") as f:
                    while chunk := f.read(1 << 24):
                        crc = zlib.crc32(chunk, crc)
                out[os.path.relpath(path, step_dir)] = [os.path.getsize(path), crc]
    return out


class Checkpointer:
    """Saves and restores ``(state, metadata)`` under ``directory`` (steps = env steps)."""

    def __init__(self, directory: str, keep: int = 3):
        self.directory = os.path.abspath(directory)
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
        self._manager = ocp.CheckpointManager(self.directory, options=options)
        self._noise = _FailedSaveNoise(self.directory)

    def steps(self) -> list[int]:
        return list(self._manager.all_steps())

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def save(self, step: int, state: Any, metadata: dict, riders: Any = None) -> None:
        """Saves ``state`` (and the evaluation episodes ``riders``, if given) with ``metadata`` at ``step``.

        Raises :class:`CheckpointSaveError` if the files cannot be written; the
        step's partial files are removed then and the earlier steps are untouched.
        If only the checksum file cannot be written, the step orbax committed stays
        (it restores, unchecked) and the error says so.
        """
        meta = {**metadata, "format_version": FORMAT_VERSION, "signature": state_signature(state), "step": step}
        items = {"state": ocp.args.StandardSave(_drop_empty(state))}
        if riders is not None:
            meta["riders_signature"] = state_signature(riders)
            items["riders"] = ocp.args.StandardSave(_drop_empty(riders))
        step_dir = os.path.join(self.directory, str(step))
        existed = step in self.steps()
        loggers = [logging.getLogger(name) for name in ("absl", "asyncio")]
        for logger in loggers:
            logger.addFilter(self._noise)
        hook = sys.unraisablehook
        if not getattr(hook, "d2ac_quiet", False):
            sys.unraisablehook = _quiet_closed_loop_hook(hook)
        try:
            self._manager.save(step, args=ocp.args.Composite(**items, meta=ocp.args.JsonSave(meta)), force=True)
            self._manager.wait_until_finished()
        except Exception as e:  # tensorstore and orbax wrap OS errors in several types
            leftover = ""
            if not existed:  # (orbax refuses a step that exists before writing anything)
                try:
                    self._remove_partial(step)
                except Exception as cleanup:  # the save's own error is the one to report
                    leftover = f"; its partial files may remain ({_cause(cleanup)})"
            # The filters and the hook stay: late writes and unretrieved futures report whenever
            # they end or are collected, up to the process's exit.
            cause = _cause(e) + leftover
            raise CheckpointSaveError(f"saving checkpoint {step_dir} failed: {cause}", cause) from None
        sys.unraisablehook = hook
        for logger in loggers:
            logger.removeFilter(self._noise)
        if jax.process_count() == 1:  # with several hosts, each writes its own files: no one sees them all
            tmp = os.path.join(step_dir, CHECKSUM_FILE + ".tmp")
            try:
                with open(tmp, "w") as f:
                    json.dump(_file_checksums(step_dir), f)
                os.replace(tmp, os.path.join(step_dir, CHECKSUM_FILE))
            except OSError as e:
                # orbax has committed the step whole; without checksums it is still read (unchecked).
                if os.path.exists(tmp):
                    os.remove(tmp)
                raise CheckpointSaveError(f"saving the checksums of checkpoint {step_dir} failed: {_cause(e)}",
                                          _cause(e)) from None

    def _remove_partial(self, step: int) -> None:
        """Removes what a failed save of the new step ``step`` left: orbax's temporary directory, or the step."""
        self._manager.reload()
        left = []
        for name in os.listdir(self.directory) if os.path.isdir(self.directory) else ():
            if name == str(step) or name.startswith(f"{step}.orbax-checkpoint-tmp"):
                path = os.path.join(self.directory, name)
                shutil.rmtree(path, ignore_errors=True)
                if os.path.exists(path):
                    left.append(path)
        self._manager.reload()
        if left:
            raise OSError(errno.EACCES, "could not remove", ", ".join(left))

    def set_aside(self, step: int) -> str:
        """Moves checkpoint ``step`` out of the steps this directory lists, keeping its files; returns where.

        To ``<directory>_skipped/<step>`` (``-2``, ``-3``, ... if that exists): a resume that skipped a
        damaged checkpoint would otherwise save its own checkpoint at that step into it, or orbax
        would delete it as an old one.
        """
        target_dir = self.directory + "_skipped"
        target, n = os.path.join(target_dir, str(step)), 1
        while os.path.exists(target):
            n += 1
            target = os.path.join(target_dir, f"{step}-{n}")
        try:
            os.makedirs(target_dir, exist_ok=True)
            os.rename(os.path.join(self.directory, str(step)), target)
        except OSError as e:
            raise CheckpointError(f"checkpoint {self.directory}/{step} is damaged and could not be moved aside "
                                  f"to {target}: {_cause(e)}; move or delete it yourself to resume from an "
                                  "older one") from None
        self._manager.reload()
        return target

    def close(self) -> None:
        """Ends orbax's background machinery; the Checkpointer is not used afterwards."""
        self._manager.close()

    def verify(self, step: int | None = None) -> None:
        """Raises CheckpointError if a file of the checkpoint changed since it was saved.

        Checkpoints without a checksum file (written before it existed, or cut
        off between orbax's commit and the checksum write) are not checked.
        """
        step = self._resolve(step)
        step_dir = os.path.join(self.directory, str(step))
        path = os.path.join(step_dir, CHECKSUM_FILE)
        if not os.path.exists(path):
            return
        try:
            with open(path) as f:
                want = json.load(f)
            if not isinstance(want, dict):
                raise ValueError("not a mapping")
        except (OSError, ValueError) as e:
            raise CheckpointCorrupt(f"checkpoint {step_dir} is corrupt: unreadable {CHECKSUM_FILE} ({e})") from None
        try:
            have = _file_checksums(step_dir)
        except OSError as e:
            raise CheckpointCorrupt(f"checkpoint {step_dir} is unreadable: {_cause(e)}") from None
        for rel, (size, crc) in sorted(want.items()):
            if rel not in have:
                raise CheckpointCorrupt(f"checkpoint {step_dir} is corrupt: {rel} is missing")
            if have[rel] != [size, crc]:
                raise CheckpointCorrupt(f"checkpoint {step_dir} is corrupt: {rel} changed since it was saved "
                                      f"({have[rel][0]} bytes, saved {size}; checksum differs)")

    def metadata(self, step: int | None = None) -> dict:
        step = self._resolve(step)
        path = os.path.join(self.directory, str(step), "meta", "metadata")
        try:
            with open(path) as f:
                return json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            raise CheckpointCorrupt(f"checkpoint {self.directory}/{step} has no readable metadata ({e}); "
                                  "it is corrupt or was not written by d2ac-jax") from None

    def restore(self, like: Any, step: int | None = None) -> tuple[Any, dict]:
        """Restores into the structure, shapes, dtypes and shardings of ``like``.

        Leaves without a sharding in ``like`` come back uncommitted on the default
        device, as a fresh run's are, so jitted functions serve both with one program.
        """
        step = self._resolve(step)
        self.verify(step)
        meta = self.metadata(step)
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(f"checkpoint {self.directory}/{step} has format version "
                                  f"{meta.get('format_version')!r}, this code reads {FORMAT_VERSION}")
        if meta.get("signature") != state_signature(like):
            raise CheckpointError(f"checkpoint {self.directory}/{step} does not match this run's state "
                                  "(different env, algorithm, delays, sizes or seed count?)")
        return self._restore_item(step, "state", like), meta

    def restore_riders(self, like: Any, step: int | None = None) -> Any | None:
        """The evaluation episodes saved with the state, in the structure of ``like``; None if none were.

        ``like`` must have the saved riders' shapes (their slot and episode
        counts are the caller's to record in the metadata).
        """
        step = self._resolve(step)
        meta = self.metadata(step)
        if "riders_signature" not in meta:
            return None
        if meta["riders_signature"] != state_signature(like):
            raise CheckpointError(f"checkpoint {self.directory}/{step}: its evaluation episodes do not match "
                                  "this run's (different evaluation episodes or slots?)")
        return self._restore_item(step, "riders", like)

    def _restore_item(self, step: int, item: str, like: Any) -> Any:
        abstract = _drop_empty(jax.tree.map(_restore_target, like))
        try:
            restored = self._manager.restore(step, args=ocp.args.Composite(**{item: ocp.args.StandardRestore(abstract)}))
        except Exception as e:  # orbax raises many types for damaged files
            raise CheckpointCorrupt(f"checkpoint {self.directory}/{step} could not be read: {_cause(e)}") from None
        return _uncommitted(_fill_empty(restored[item], like), like)

    def _resolve(self, step: int | None) -> int:
        if step is None:
            step = self.latest_step()
        if step is None:
            raise CheckpointError(f"no checkpoint found in {self.directory}")
        if step not in self.steps():
            raise CheckpointError(f"no checkpoint for step {step} in {self.directory}; have {self.steps()}")
        return step
