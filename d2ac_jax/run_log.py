"""Per-seed metrics of a run: JSONL, CSV and TensorBoard event files.

Files under the run directory::

    train.jsonl / train.csv   one row per run (seed) per logged chunk
    eval.jsonl  / eval.csv    one row per run (seed) per evaluation
    tb/seed_<i>/              TensorBoard events (tensorboardX); tb/<delay>_seed_<i>/ in a delay sweep

Every row has ``seed``, ``env_steps``, ``updates`` and ``wall_time`` (s since
the run started, summed over resumes); rows of a delay sweep also ``delay``. On resume, rows past the restored
checkpoint are dropped so no step is logged twice.
"""

from __future__ import annotations

import csv
import json
import math
import os
from typing import Mapping

import numpy as np

__all__ = ["RunLog", "read_jsonl", "write_jsonl", "last_evaluation"]

STREAMS = ("train", "eval")


def _clean(v):
    v = float(v)
    return None if math.isnan(v) else v


def read_jsonl(path: str) -> list[dict]:
    """The rows of a JSONL file; a last line cut off mid-row (the process was killed) is left out."""
    if not os.path.exists(path):
        return []
    with open(path) as f:
        lines = f.readlines()
    rows = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1 and not line.endswith("\n"):
                break
            raise
    return rows


def write_jsonl(path: str, rows: list[dict]) -> None:
    """Replaces ``path`` by ``rows`` at once (a temporary file, then a rename), so a kill mid-write
    leaves the old rows whole."""
    with open(path + ".tmp", "w") as f:
        f.writelines(json.dumps(row) + "\n" for row in rows)
    os.replace(path + ".tmp", path)


def last_evaluation(run_dir: str) -> tuple[int | None, list[dict]]:
    """``(env_steps, rows)`` of the newest evaluation in ``run_dir/eval.jsonl``, rows in run order.

    Only rows with a ``return_mean`` count; ``(None, [])`` if there are none.
    """
    rows = [r for r in read_jsonl(os.path.join(run_dir, "eval.jsonl")) if r.get("return_mean") is not None]
    if not rows:
        return None, []
    step = max(r["env_steps"] for r in rows)
    return step, [r for r in rows if r["env_steps"] == step]


class RunLog:
    def __init__(self, directory: str, num_seeds: int, tensorboard: bool = True, purge_step: int | None = None,
                 delays: list[str] | None = None):
        """``num_seeds`` runs, or ``len(delays) * num_seeds`` when ``delays`` names a sweep's settings."""
        self.directory = directory
        self.labels = ([{"seed": i} for i in range(num_seeds)] if not delays else
                       [{"seed": i, "delay": d} for d in delays for i in range(num_seeds)])
        os.makedirs(directory, exist_ok=True)
        self._writers = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            names = [f"seed_{lab['seed']}" if "delay" not in lab else
                     f"{lab['delay'].replace(':', '').replace('/', '_')}_seed_{lab['seed']}" for lab in self.labels]
            self._writers = [SummaryWriter(os.path.join(directory, "tb", n), purge_step=purge_step) for n in names]

    def truncate_after(self, env_steps: int, eval_from: int | None = None) -> None:
        """Drops rows logged after ``env_steps`` (the checkpoint a resume starts from).

        ``eval_from``: also the evaluations of ``env_steps >= eval_from`` (one the resumed run makes again).
        """
        for stream in STREAMS:
            last = env_steps if stream != "eval" or eval_from is None else min(env_steps, eval_from - 1)
            rows = [r for r in read_jsonl(self._path(stream, "jsonl")) if r["env_steps"] <= last]
            self._rewrite(stream, rows)

    def write(self, stream: str, env_steps: int, updates: int, wall_time: float,
              metrics: Mapping[str, np.ndarray]) -> None:
        """``metrics``: name -> array ``[runs]`` (runs in the order of ``self.labels``)."""
        rows = []
        for run, label in enumerate(self.labels):
            row = {**label, "env_steps": int(env_steps), "updates": int(updates),
                   "wall_time": round(float(wall_time), 3)}
            row.update({k: _clean(np.asarray(v).reshape(-1)[run]) for k, v in sorted(metrics.items())})
            rows.append(row)
            if self._writers:
                for k, v in row.items():
                    if k not in ("seed", "delay", "env_steps") and v is not None:
                        self._writers[run].add_scalar(f"{stream}/{k}", v, env_steps)
        with open(self._path(stream, "jsonl"), "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
        self._append_csv(stream, rows)

    def flush(self) -> None:
        for w in self._writers or ():
            w.flush()

    def close(self) -> None:
        for w in self._writers or ():
            w.close()

    def _path(self, stream: str, ext: str) -> str:
        return os.path.join(self.directory, f"{stream}.{ext}")

    def _append_csv(self, stream: str, rows: list[dict]) -> None:
        path = self._path(stream, "csv")
        new = not os.path.exists(path)
        if not new:
            with open(path) as f:
                header = next(csv.reader(f), None)
            if header != list(rows[0]):  # columns changed: rewrite from the JSONL, the full record
                self._rewrite(stream, read_jsonl(self._path(stream, "jsonl")), jsonl=False)
                return
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            if new:
                w.writeheader()
            w.writerows(rows)

    def _rewrite(self, stream: str, rows: list[dict], jsonl: bool = True) -> None:
        if jsonl:
            write_jsonl(self._path(stream, "jsonl"), rows)
        fields = list(dict.fromkeys(k for row in rows for k in row))
        with open(self._path(stream, "csv"), "w", newline="") as f:
            if fields:
                w = csv.DictWriter(f, fieldnames=fields)
                w.writeheader()
                w.writerows(rows)
