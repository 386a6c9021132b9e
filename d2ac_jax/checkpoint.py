"""Checkpoints of the full training state with orbax.

A checkpoint holds the whole ``TrainState`` of every seed (parameters,
targets, optimiser states, temperature, PRNG keys, env and delay-queue state,
counters and, by default, the replay buffer) plus JSON metadata: the config,
the env-step counter and a structural signature of the state. orbax writes
each step into a temporary directory and renames it when complete, so a crash
mid-write leaves the previous checkpoint intact; only the last ``keep`` are
kept.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import Any

import jax
import orbax.checkpoint as ocp

__all__ = ["CheckpointError", "Checkpointer", "state_signature"]

FORMAT_VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, or does not fit this run."""


def state_signature(state: Any) -> str:
    """A hash of the state's tree structure, shapes and dtypes."""
    leaves, treedef = jax.tree.flatten(state)
    desc = str(treedef) + "|" + ";".join(f"{x.shape}:{x.dtype}" for x in leaves)
    return hashlib.sha256(desc.encode()).hexdigest()[:16]


class Checkpointer:
    """Saves and restores ``(state, metadata)`` under ``directory`` (steps = env steps)."""

    def __init__(self, directory: str, keep: int = 3):
        self.directory = os.path.abspath(directory)
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
        self._manager = ocp.CheckpointManager(self.directory, options=options)

    def steps(self) -> list[int]:
        return list(self._manager.all_steps())

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def save(self, step: int, state: Any, metadata: dict) -> None:
        meta = {**metadata, "format_version": FORMAT_VERSION, "signature": state_signature(state), "step": step}
        self._manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                                         meta=ocp.args.JsonSave(meta)), force=True)
        self._manager.wait_until_finished()

    def metadata(self, step: int | None = None) -> dict:
        step = self._resolve(step)
        path = os.path.join(self.directory, str(step), "meta", "metadata")
        try:
            with open(path) as f:
                return json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            raise CheckpointError(f"checkpoint {self.directory}/{step} has no readable metadata ({e}); "
                                  "it is corrupt or was not written by d2ac-jax") from None

    def restore(self, like: Any, step: int | None = None) -> tuple[Any, dict]:
        """Restores into the structure, shapes, dtypes and shardings of ``like``."""
        step = self._resolve(step)
        meta = self.metadata(step)
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(f"checkpoint {self.directory}/{step} has format version "
                                  f"{meta.get('format_version')!r}, this code reads {FORMAT_VERSION}")
        if meta.get("signature") != state_signature(like):
            raise CheckpointError(f"checkpoint {self.directory}/{step} does not match this run's state "
                                  "(different env, algorithm, delays, sizes or seed count?)")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        try:
            restored = self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract),
                                                                           meta=ocp.args.JsonRestore()))
        except Exception as e:  # orbax raises many types for damaged files
            raise CheckpointError(f"checkpoint {self.directory}/{step} could not be read: "
                                  f"{type(e).__name__}: {str(e).splitlines()[0][:200]}") from None
        return restored["state"], meta

    def _resolve(self, step: int | None) -> int:
        if step is None:
            step = self.latest_step()
        if step is None:
            raise CheckpointError(f"no checkpoint found in {self.directory}")
        if step not in self.steps():
            raise CheckpointError(f"no checkpoint for step {step} in {self.directory}; have {self.steps()}")
        return step
