#!/usr/bin/env bash
# The performance issue's GPU benchmark in parts that each fit a 10-minute command.
#
#   experiments/bench_gpu.sh PART OUT_DIR      (PART: 1, 2, 3, 4 or all)
#
#   1  env, update and memory sections; updates at highest precision and with
#      the cuBLASLt epilogue flag (about 6 min)
#   2  end-to-end at 4096 envs x 204 updates: ours sac, ours d2ac, brax SAC (about 6 min)
#   3  end-to-end at 160 envs x 8 updates, then the seeds section (about 8 min)
#   4  paper-scale run of d2ac, 1 and 8 seeds, extrapolated from 1e5 updates (about 5 min)
#
# Every part writes OUT_DIR/partN.md (what bench.py printed) and partN*.json.
# Run the parts back to back on one machine so that the table comes from one device.
set -u
part=${1:?PART (1-4 or all)}; out=${2:?OUT_DIR}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
py=${PYTHON:-python3}
export PYTHONUNBUFFERED=1
run() {  # run NAME TIMEOUT_S ARGS...: one bench command, its output kept as it comes
  local name=$1 limit=$2; shift 2
  timeout "$limit" "$@" 2>&1 | grep -v "Failed to import\|UserWarning\|warnings.warn" | tee "$out/$name.md"
}
p1() {
  run part1 300 $py "$here/bench.py" --gpu --only env,update,memory --json "$out/part1.json"
  JAX_DEFAULT_MATMUL_PRECISION=highest run part1_highest 90 $py "$here/bench_update.py" --algos d2ac,dsac,sac \
    --seeds 1 --updates 2000 --json "$out/part1_highest.json"
  XLA_FLAGS=--xla_gpu_enable_cublaslt=true run part1_cublaslt 90 $py "$here/bench_update.py" --algos d2ac,sac \
    --seeds 1,8 --updates 2000 --json "$out/part1_cublaslt.json"
}
p2() { run part2 560 $py "$here/bench.py" --gpu --only e2e --e2e 4096x204 --json "$out/part2.json"; }
p3() {
  run part3a 300 $py "$here/bench.py" --gpu --only e2e --e2e 160x8 --json "$out/part3a.json"
  run part3b 270 $py "$here/bench.py" --gpu --only seeds --json "$out/part3b.json"
}
p4() { run part4 560 $py "$here/bench.py" --gpu --only paper --paper 4096x204 --paper-seeds 1,8 --json "$out/part4.json"; }
case $part in
  1) p1 ;; 2) p2 ;; 3) p3 ;; 4) p4 ;;
  all) p1; p2; p3; p4 ;;
  *) echo "PART must be 1, 2, 3, 4 or all" >&2; exit 2 ;;
esac
