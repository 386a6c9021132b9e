#!/usr/bin/env bash
# One GPU command of the paper's comparisons (experiments/paper_table.py), as docs/RESULTS.md ran them.
#
#   OUT=DIR [LIMIT=555] [MINLEFT=480] experiments/paper_gpu.sh --envs walker2d --algos dsac [FLAG ...] [-- TRAIN_FLAG ...]
#
# The flags go to paper_table.py; without a `--`, the training flags are the paper runs' own
# (256 envs x 13 updates per vector step, 4e6 env steps, evaluations every 5e5). Before it runs:
# every run directory in FROM (default results/paper) that RUNS (default runs/paper) lacks is
# copied there, so finished programs are skipped and a part already made keeps its delays. After:
# the run directories it wrote to go, without checkpoints/, into OUT/paper_runs.tgz (unpack with
# `tar xzf OUT/paper_runs.tgz -C results/paper`); its log is OUT/paper_table.log, and
# OUT/device.txt names the card's memory and driver and the JAX version (each summary.json names
# the device and JAX version its program ran on). RUNS keeps the checkpoints, so
# the same command on the same machine resumes a program that its time limit stopped.
# The exit code is paper_table.py's: 0 when every selected run has finished, 3 when some are left.
set -uo pipefail
: "${OUT:?set OUT to the folder for the log and the tarball}"
LIMIT=${LIMIT:-555}
MINLEFT=${MINLEFT:-480}
RUNS=${RUNS:-runs/paper}
FROM=${FROM:-results/paper}
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

train_flags=(--num-envs 256 --set updates_per_step=13 --total-steps 4000000 --set log_every=256000
             --eval-every 500000)
has_sep=0
for a in "$@"; do [ "$a" = -- ] && has_sep=1; done
[ $has_sep = 1 ] && train_flags=() || train_flags=(-- "${train_flags[@]}")

mkdir -p "$OUT" "$RUNS"
# Compiled programs stay on the machine for a later command of the same shapes.
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$PWD/runs/jaxcache}
for d in "$FROM"/*/; do
  [ -d "$d" ] || continue
  name=$(basename "$d")
  [ -e "$RUNS/$name" ] || cp -r "$d" "$RUNS/$name"
done

{ date -u; command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
  # The version from the package metadata: importing jax here would start CUDA once more for nothing.
  "$PY" -c 'from importlib.metadata import version; print("jax", version("jax"))'; } > "$OUT/device.txt" 2>&1

"$PY" experiments/paper_table.py --out "$RUNS" --time-limit "$LIMIT" --min-left "$MINLEFT" "$@" "${train_flags[@]}" \
  > "$OUT/paper_table.log" 2>&1
rc=$?
echo "paper_table.py exit code $rc, $(date -u)" >> "$OUT/paper_table.log"

# paper_table.py announces each program it starts or resumes with a line "== NAME: ARGS".
changed=()
while read -r name; do
  [ -d "$RUNS/$name" ] && changed+=("$name")
done < <(sed -n 's/^== \([^:]*\): .*/\1/p' "$OUT/paper_table.log")
if [ ${#changed[@]} -gt 0 ]; then
  tar czf "$OUT/paper_runs.tgz" -C "$RUNS" --exclude=checkpoints "${changed[@]}"
  echo "packed into $OUT/paper_runs.tgz: ${changed[*]}" >> "$OUT/paper_table.log"
else
  echo "no run directory changed: nothing packed" >> "$OUT/paper_table.log"
fi
tail -n 25 "$OUT/paper_table.log"
exit $rc
