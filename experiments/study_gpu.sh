#!/usr/bin/env bash
# A study longer than one 10-minute device command: start it detached, then collect it.
#
#   experiments/study_gpu.sh start "STUDY ARGS" ["STUDY ARGS" ...]
#   experiments/study_gpu.sh start-train NAME "TRAIN ARGS" [NAME "TRAIN ARGS" ...]
#   experiments/study_gpu.sh wait SECONDS
#
# start: one detached stream of experiments/sdr_law_study.py per quoted argument list
# (e.g. "--envs hopper --variants send/fallback --layout 1024x51"), each writing to $STUDY
# (default /tmp/study). Streams share the GPU, each with an equal part of its memory: a second
# stream compiles while the first trains. The code runs from a copy in ${STUDY}_code, so a
# later command may bring another working tree. start-train runs `python -m d2ac_jax.train
# --out $STUDY/NAME --no-tensorboard TRAIN ARGS` streams the same way (e.g. the front door at
# 4 seeds: NAME "--env hopper --delay uniform --seeds 4"). $PYTHONPATH must already hold the wheels (the
# device's install line); it is kept, with the code's copy in front.
# wait: returns when no stream runs or SECONDS have passed, prints each stream's last lines,
# and packs $STUDY without checkpoints into $OUT/study.tgz (unpack study run directories into
# results/sdr_law/, train ones into results/front_door/). The machine must not go idle between
# calls: chain them. start and start-train exit 1 when a stream has died within 5 s. $FRACTION
# (e.g. 0.3) sets each stream's part of GPU memory, leaving the rest to a process of your own (give
# it XLA_PYTHON_CLIENT_MEM_FRACTION).
set -uo pipefail
STUDY=$(realpath -m "${STUDY:-/tmp/study}")
CODE=${STUDY}_code
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[[ "$PY" == */* && "$PY" != /* ]] && PY=$PWD/$PY  # the streams run from $CODE
running() { pgrep -f "(sdr_law_study\.py|d2ac_jax\.train) --out $STUDY(/[^ ]*)?( |\$)" > /dev/null; }

# prepare N: refuse a second set of streams, copy the code, record the device; prints each stream's memory fraction
prepare() {
  running && { echo "error: a stream already writes to $STUDY" >&2; exit 2; }
  [[ -z "${FRACTION:-}" || "$FRACTION" =~ ^0?\.[0-9]*[1-9][0-9]*$ ]] \
    || { echo "error: FRACTION='$FRACTION' is not a number between 0 and 1 (e.g. 0.45)" >&2; exit 2; }
  # refused before anything of an earlier study is removed
  local fraction
  fraction=$("$PY" -c "import sys; f = ${FRACTION:-round(0.9 / $1, 2)}
sys.exit(f'error: FRACTION={f} x $1 streams is more than the GPU memory') if f * $1 > 0.95 else print(f)") || exit 2
  rm -rf "$CODE" "$STUDY"/stream*.log "$STUDY"/stream*.pid && mkdir -p "$CODE" "$STUDY" && cp -r d2ac_jax experiments configs "$CODE/" \
    || { echo "error: cannot prepare $STUDY and $CODE" >&2; exit 2; }
  { date -u; command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version \
      --format=csv,noheader; PYTHONPATH=$CODE:${PYTHONPATH:-} "$PY" -c \
      "import jax; print('jax', jax.__version__, jax.devices())"; } > "$STUDY/device.txt" 2>&1
  echo "$fraction"
}

# launch I FRACTION ARGS...: one detached stream, its output in $STUDY/streamI.log
launch() {
  local i=$1 fraction=$2
  shift 2
  # $! is the stream's own process: setsid and nohup exec into it
  (cd "$CODE" || exit 2; PYTHONPATH=$CODE:${PYTHONPATH:-} XLA_PYTHON_CLIENT_MEM_FRACTION=$fraction \
    setsid nohup "$PY" "$@" > "$STUDY/stream$i.log" 2>&1 < /dev/null & echo $! > "$STUDY/stream$i.pid")
}

alive() { kill -0 "$(cat "${1%.log}.pid")" 2> /dev/null; }

show_started() {
  # Until every stream has printed the trainer's banner (it is set up: its flags and run directory
  # were taken) or exited, at most 30 s: a slow start is not taken for a stream that lives on.
  local end=$((SECONDS + 30)) f pending
  sleep 2
  while [ $SECONDS -lt $end ]; do
    pending=0
    for f in "$STUDY"/stream*.log; do
      alive "$f" && ! grep -q '^d2ac-jax ' "$f" && pending=1
    done
    [ $pending -eq 0 ] && break
    sleep 1
  done
  cat "$STUDY/device.txt"
  local dead=0
  for f in "$STUDY"/stream*.log; do
    echo "== $f"; tail -n 2 "$f"
    # a stream that is gone already and did not finish cleanly (bad flags, a taken run directory)
    if ! alive "$f" && ! grep -qE '^(done|wrote) ' "$f"; then
      echo "error: stream ${f##*/} ended at once" >&2; dead=1
    fi
  done
  return $dead
}

case "${1:-}" in
  start)
    shift
    [ $# -ge 1 ] || { echo "error: start needs at least one quoted list of study arguments" >&2; exit 2; }
    fraction=$(prepare $#) || exit 2
    i=0
    set -f  # each stream's arguments are split into words, never globbed
    for args in "$@"; do
      i=$((i + 1))
      # shellcheck disable=SC2086  # each stream's arguments are one word-split list by design
      launch $i "$fraction" experiments/sdr_law_study.py --out "$STUDY" $args
    done
    set +f
    show_started ;;
  start-train)
    shift
    [ $# -ge 2 ] && [ $(($# % 2)) -eq 0 ] || { echo "error: start-train needs NAME \"TRAIN ARGS\" pairs" >&2; exit 2; }
    names=" "
    for ((j = 1; j <= $#; j += 2)); do
      [[ "${!j}" =~ ^[A-Za-z0-9_][A-Za-z0-9_.-]*$ ]] \
        || { echo "error: run name '${!j}' is not a letter, digit or _ then [A-Za-z0-9_.-]*" >&2; exit 2; }
      [[ "$names" == *" ${!j} "* ]] && { echo "error: run name '${!j}' is given twice" >&2; exit 2; }
      names+="${!j} "
    done
    fraction=$(prepare $(($# / 2))) || exit 2
    i=0
    set -f
    while [ $# -gt 0 ]; do
      i=$((i + 1))
      # shellcheck disable=SC2086
      launch $i "$fraction" -m d2ac_jax.train --out "$STUDY/$1" --no-tensorboard $2
      shift 2
    done
    set +f
    show_started ;;
  wait)
    [ $# -eq 2 ] || { echo "error: wait needs SECONDS" >&2; exit 2; }
    end=$((SECONDS + $2))
    while [ $SECONDS -lt $end ] && running; do sleep 10; done
    running && echo "RUNNING" || echo "DONE"
    for f in "$STUDY"/stream*.log; do echo "== $f"; grep -v '^\s*$' "$f" | tail -n 3; done
    if [ -n "${OUT:-}" ]; then
      # While streams run, files change under tar: its exit status 1 ("changed as we read it") is fine.
      tar --exclude=checkpoints --exclude=tb --warning=no-file-changed -czf "$OUT/study.tgz" \
        -C "$(dirname "$STUDY")" "$(basename "$STUDY")" || [ $? -eq 1 ]
    fi ;;
  *)
    echo "usage: experiments/study_gpu.sh start \"STUDY ARGS\" [...] | start-train NAME \"TRAIN ARGS\" [...] | wait SECONDS" >&2; exit 2 ;;
esac
