#!/usr/bin/env bash
# Start a training run, stop it with SIGTERM after its first chunks, resume it to the end.
#
#   experiments/interrupt_resume.sh OUT_DIR [SECONDS_AFTER_COMPILE] -- TRAIN_FLAGS...
#
# e.g. (the product issue's GPU check):
#   experiments/interrupt_resume.sh /tmp/s4 10 -- --env hopper --delay gamma --seeds 4 \
#       --num-envs 640 --set updates_per_step=32 --total-steps 400000 --set log_every=64000
#
# The signal goes to the trainer's pid alone: a signal to the whole process group
# (a terminal's Ctrl-C, `timeout`) can also kill the compiler mid-compile.
set -u
out=${1:?OUT_DIR}; shift
wait_s=10
if [ "${1:-}" != "--" ] && [ -n "${1:-}" ]; then wait_s=$1; shift; fi
[ "${1:-}" = "--" ] && shift
py=${PYTHON:-python3}
log1="$out.part1.log"; log2="$out.part2.log"
start=$(date +%s)
PYTHONUNBUFFERED=1 $py -m d2ac_jax.train --out "$out" --no-tensorboard "$@" > "$log1" 2>&1 &
pid=$!
until grep -q "compiled a chunk" "$log1" || ! kill -0 $pid 2>/dev/null; do sleep 1; done
sleep "$wait_s"
kill -TERM $pid 2>/dev/null
wait $pid; code1=$?
echo "part 1: exit code $code1 after $(( $(date +%s) - start )) s"; grep -v "warp" "$log1"
PYTHONUNBUFFERED=1 $py -m d2ac_jax.train --resume "$out" > "$log2" 2>&1; code2=$?
echo "part 2 (resume): exit code $code2, $(( $(date +%s) - start )) s in all"; grep -v "warp" "$log2"
[ $code2 -eq 0 ]
