#!/usr/bin/env bash
# The performance issue's GPU benchmark as steps that fit a 10-minute command.
#
#   BUDGET=560 experiments/bench_gpu.sh OUT_DIR STEP [STEP ...]
#
# Steps run in the order given, each under min(its own cap, what is left of BUDGET seconds);
# a step with under 30 s left is skipped and says so. Steps (cap in s):
#   e2e4096   c. end-to-end, 4096 envs x 204 updates: ours sac, ours d2ac, brax SAC      (300)
#   e2e160    c. the same at 160 envs x 8 updates (ours sac, brax SAC, then ours d2ac)      (520)
#   e2ebrax   c. 4096 x 204, ours sac and brax SAC only (when d2ac's row is already in)    (290)
#   update    b. updates, 1 and 8 seeds, d2ac/dsac/sac, default matmul precision          (110)
#   d2acbase  b. d2ac updates alone, 1 and 8 seeds: the same-call baseline of the variants (60)
#   highest   b. d2ac and sac updates, 1 seed, JAX_DEFAULT_MATMUL_PRECISION=highest        (90)
#   targetpass b. d2ac under hindsight (target pass on one row per window) and send (the whole
#             window), dsac beside them, 1, 8 and 16 seeds                                 (150)
#   paper     f. paper-scale d2ac, 8 then 1 seed, extrapolated from 1e5 updates; e. memory (230)
#   memory    e. training state per seed with a 1e6-transition buffer (alone: its process
#             peak is of this step only)                                                 (60)
#   seqstart  f. the 1-seed paper row, its chunk compiled after init, not alongside       (170)
#   paper1    f. the 1-seed paper row as the trainer starts (run right after seqstart)    (170)
#   seeds     d. d2ac training with 1, 4, 16, 64 vmapped seeds (each count compiles its own
#             program: 1 and 4 took the whole 190 s of session 8's H100 call)             (420)
#   seeds1664 d. the same with 1, 16 and 64 seeds (1 as the same-call base)                (330)
#   profile   where a d2ac update's device time goes, 1 and 8 seeds, by phase (profile_update.py;
#             no CUDA graphs, so that every kernel names its HLO op)                       (80)
#   profileit the trainer's whole d2ac iteration at 4096 envs x 204 updates, 1 seed, by phase (120)
#   profileit8 the same with 8 vmapped seeds (4096 envs each), for the 8-seed target       (150)
#   e2ed2ac   ours d2ac alone at 4096 x 204, a fresh process: the baseline of autotune0    (150)
#   autotune0 the same with XLA's GEMM autotuning off (--xla_gpu_autotune_level=0): start-up
#             and steady state, for the cold-start 1-seed target                          (150)
#   cublaslt  d2ac updates with --xla_gpu_enable_cublaslt=true (fused bias+GELU epilogues) (60)
#   triton    d2ac updates with --xla_gpu_triton_gemm_any=true (elementwise ops fused into gemms) (60)
#   bf16      d2ac updates with the target pass in bfloat16 (config target_dtype)           (60)
#   ltbf16    cublaslt and bf16 together                                                  (60)
#   schedule  odd updates_per_step under the run vmap: per-update cond vs shared phase, sac and
#             d2ac, 16 runs x 13 updates (experiments/bench_schedule.py)                    (150)
#   scaling1  the 8-GPU issue's sweep on the one GPU there is: weak (4 runs) and strong (8 runs)
#             baselines of experiments/bench_scaling.py --gpu --devices 1                  (200)
#   env       a. raw vs delayed env steps/s at 128, 1024 and 4096 envs                    (150)
#   cli       f. the front door itself, `python -m d2ac_jax.train --env hopper --delay uniform`
#             (1 seed, evaluations included), timed as a process: 1e6 updates of the default
#             256 x 13 outlast one command, so --time-limit stops it (resumable); CLI_ARGS="--num-envs
#             4096 --set updates_per_step=204 --set log_every=409600" times 1e6 wide updates; its logs are
#             kept in OUT_DIR/cli/, its checkpoints (too big to bring back) are not;
#             CLI_ARGS (e.g. a toy env for a CPU check) are appended to its command    (575)
#   all       every step above, in this order, over several commands' worth of time
#
# A step skipped or cut by its time limit says so in OUT_DIR/STEP.md; the exit status of
# its command is the last line there ("exit status N"; 124 = cut by the limit).
#
# Every step writes OUT_DIR/STEP.md (what it printed, kept as it comes) and STEP.json.
# Run the steps on one machine (back-to-back calls) so that the table comes from one device.
set -u
out=${1:?OUT_DIR}; shift
[ $# -gt 0 ] || { echo "give at least one STEP (see the header)" >&2; exit 2; }
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
py=${PYTHON:-python3}
export PYTHONUNBUFFERED=1
budget=${BUDGET:-560}
start=$(date +%s)
run() {  # run NAME CAP ARGS...: one step under min(CAP, time left), its output kept as it comes
  local name=$1 cap=$2; shift 2
  local left=$(( budget - ($(date +%s) - start) ))
  local limit=$(( cap < left ? cap : left ))
  if [ "$limit" -lt 30 ]; then
    echo "($name skipped: ${left} s of the budget left)" | tee "$out/$name.md"
    return 3
  fi
  echo "== $name (limit ${limit} s)"
  timeout "$limit" "$@" 2>&1 | grep --line-buffered -v "Failed to import\|UserWarning\|warnings.warn" \
    | tee "$out/$name.md"
  local status=${PIPESTATUS[0]}
  echo "exit status $status" | tee -a "$out/$name.md"
  return "$status"
}
d2ac_updates() {  # d2ac_updates NAME [ARGS...]: d2ac updates, 1 and 8 seeds, under the caller's env (cap 60 s)
  local name=$1; shift
  run "$name" 60 $py "$here/bench_update.py" --algos d2ac --seeds 1,8 --updates 2000 --json "$out/$name.json" "$@"
}
d2ac_e2e() {  # d2ac_e2e NAME: ours d2ac alone at 4096 x 204 in a fresh process, under the caller's env (cap 150 s)
  run "$1" 150 $py "$here/bench.py" --gpu --only e2e --e2e 4096x204 --trainers d2ac --json "$out/$1.json"
}
traced() {  # traced NAME CAP ARGS...: profile_update.py without CUDA graphs, so that every kernel names its HLO op
  local name=$1 cap=$2; shift 2
  XLA_FLAGS=--xla_gpu_enable_command_buffer= run "$name" "$cap" $py "$here/profile_update.py" --algo d2ac \
    --json "$out/$name.json" "$@"
}
step() {
  case $1 in
    e2e4096) run e2e4096 300 $py "$here/bench.py" --gpu --only e2e --e2e 4096x204 --json "$out/e2e4096.json" ;;
    e2ebrax) run e2ebrax 290 $py "$here/bench.py" --gpu --only e2e --e2e 4096x204 --trainers sac,brax \
               --json "$out/e2ebrax.json" ;;
    e2e160) run e2e160 520 $py "$here/bench.py" --gpu --only e2e --e2e 160x8 --trainers sac,brax,d2ac \
              --json "$out/e2e160.json" ;;
    d2acbase) d2ac_updates d2acbase ;;
    update) run update 110 $py "$here/bench_update.py" --algos d2ac,dsac,sac --seeds 1,8 --updates 2000 \
              --json "$out/update.json" ;;
    targetpass) run targetpass 150 $py "$here/bench_update.py" --algos d2ac,dsac --laws hindsight,send \
                  --seeds 1,8,16 --updates 2000 --json "$out/targetpass.json" ;;
    highest) JAX_DEFAULT_MATMUL_PRECISION=highest run highest 90 $py "$here/bench_update.py" --algos d2ac,sac \
               --seeds 1 --updates 2000 --json "$out/highest.json" ;;
    paper) run paper 230 $py "$here/bench.py" --gpu --only paper,memory --paper 4096x204 --paper-seeds 8,1 \
             --json "$out/paper.json" ;;
    memory) run memory 60 $py "$here/bench.py" --gpu --only memory --json "$out/memory.json" ;;
    seqstart) run seqstart 170 $py "$here/bench.py" --gpu --only paper --paper 4096x204 --paper-seeds 1 \
                --sequential-start --json "$out/seqstart.json" ;;
    paper1) run paper1 170 $py "$here/bench.py" --gpu --only paper --paper 4096x204 --paper-seeds 1 \
              --json "$out/paper1.json" ;;
    seeds) run seeds 420 $py "$here/bench.py" --gpu --only seeds --json "$out/seeds.json" ;;
    seeds1664) run seeds1664 330 $py "$here/bench.py" --gpu --only seeds --seed-counts 1,16,64 \
                 --json "$out/seeds1664.json" ;;
    profile) traced profile 80 --seeds 1,8 --updates 100 ;;
    profileit) traced profileit 120 --seeds "" --iteration 4096x204 --iterations 10 ;;
    profileit8) traced profileit8 150 --seeds "" --iteration 4096x204 --iteration-seeds 8 --iterations 5 ;;
    e2ed2ac) d2ac_e2e e2ed2ac ;;
    autotune0) XLA_FLAGS=--xla_gpu_autotune_level=0 d2ac_e2e autotune0 ;;
    cublaslt) XLA_FLAGS=--xla_gpu_enable_cublaslt=true d2ac_updates cublaslt ;;
    triton) XLA_FLAGS=--xla_gpu_triton_gemm_any=true d2ac_updates triton ;;
    cli) local t0 run_dir=/tmp/d2ac_cli_run extra status
         read -ra extra <<<"${CLI_ARGS:-}"
         rm -rf "$run_dir"
         t0=$(date +%s)
         run cli 575 $py -m d2ac_jax.train --env hopper --delay uniform --out "$run_dir" --no-tensorboard \
           --time-limit 555 "${extra[@]}"
         status=$?
         [ "$status" -eq 3 ] && return  # skipped: no run to report
         echo "process wall time: $(( $(date +%s) - t0 )) s (exit status $status)" | tee -a "$out/cli.md"
         mkdir -p "$out/cli" && cp "$run_dir"/*.csv "$run_dir"/*.jsonl "$run_dir"/*.json "$run_dir"/*.yaml \
           "$out/cli/" 2>/dev/null ;;
    bf16) d2ac_updates bf16 --target-dtype bfloat16 ;;
    ltbf16) XLA_FLAGS=--xla_gpu_enable_cublaslt=true d2ac_updates ltbf16 --target-dtype bfloat16 ;;
    schedule) run schedule 150 bash -c "$py $here/bench_schedule.py --algo sac --runs 16 && \
                $py $here/bench_schedule.py --algo d2ac --runs 16" ;;
    scaling1) run scaling1 200 $py "$here/bench_scaling.py" --gpu --devices 1 --json "$out/scaling1.json" ;;
    env) run env 150 $py "$here/bench.py" --gpu --only env --json "$out/env.json" ;;
    *) echo "unknown step $1 (see the header)" >&2; exit 2 ;;
  esac
}
for s in "$@"; do
  if [ "$s" = all ]; then
    budget=100000
    for t in e2e4096 e2e160 e2ebrax update d2acbase targetpass highest paper memory seqstart paper1 seeds seeds1664 profile profileit profileit8 e2ed2ac autotune0 cublaslt \
             triton bf16 ltbf16 schedule scaling1 env cli; do step $t; done
  else
    step "$s"
  fi
done
