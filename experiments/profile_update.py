"""Where an update's time goes: ``python experiments/profile_update.py --algo d2ac --seeds 1,8``.

For each seed count it compiles the trainer's update loop on a synthetic
batch (as ``bench_update.py`` times it), runs it once to warm up, then once
under ``jax.profiler`` and reads the device events of the trace back
(``trace.json.gz``). It prints, per update: wall time, device busy time (the
union of kernel intervals, so gaps are launch or host overhead), kernel
count, XLA's own FLOP and byte counts of one update, the kernel time of each
phase of the update and the kernels that take the most time with the HLO op
each came from.

Phases are the ``jax.named_scope`` names the learner puts on its code
(:data:`PHASES`): a kernel's HLO instruction is looked up in the optimized HLO
of the compiled loop, and the instruction's ``op_name`` metadata names its
phase (:func:`phase_of_instructions`). A fusion carries one op_name (XLA keeps
its root's), so a fusion mixing two phases counts for one. The synthetic batch
is a constant, so ``sample_batch`` is empty here (it is not in
``bench_update``'s timings either).

On CPU there are no device kernel events; the script then says so and prints
the wall time, XLA's counts and how many HLO instructions each phase has.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import sys
import tempfile
import time

import jax

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_update  # noqa: E402

# The named scopes of the learner (d2ac_jax.agents.actor_critic) and the trainer (d2ac_jax.trainer).
PHASES = ("target_pass", "critic_grad", "actor_step", "sample_batch", "env_step", "buffer_insert")

# "  [ROOT ]%name = <shape> <opcode>(...), ..., metadata={op_name="a/b/c" ...}"; the '%' is optional.
_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(.*)$")
_OP_NAME = re.compile(r'metadata=\{[^}]*?\bop_name="([^"]*)"')


def phase_of_path(op_name: str, phases=PHASES) -> str:
    """The first of ``phases`` that is a component of ``op_name`` ("a/jvp(b)/c": a, b, c), else "other"."""
    for part in op_name.split("/"):
        # A transform wraps the scope names under it: "transpose(jvp(critic_grad))".
        for word in re.split(r"[()]", part):
            if word in phases:
                return word
    return "other"


def phase_of_instructions(hlo_text: str, phases=PHASES) -> dict[str, str]:
    """Instruction name (no ``%``) -> phase, for every instruction of an HLO module's text.

    ``hlo_text``: e.g. ``compiled.as_text()`` (optimized HLO, fused
    computations included). An instruction's phase is the first of
    ``phases`` among the components of its ``metadata={op_name="..."}``
    path (outermost first), "other" when none is or it has no op_name.
    """
    out = {}
    for line in hlo_text.splitlines():
        m = _INSTRUCTION.match(line)
        if not m:
            continue
        op = _OP_NAME.search(m.group(2))
        out[m.group(1)] = phase_of_path(op.group(1), phases) if op else "other"
    return out


def kernel_phase(kernel: dict, phases_by_instruction: dict[str, str], phases=PHASES) -> str:
    """The phase of a trace kernel: through its HLO instruction, else its op_name; "unattributed"."""
    args = kernel.get("args", {})
    candidates = [str(args.get("hlo_op", "")), str(args.get("long_name", "")).split(" ")[0], kernel.get("name", "")]
    for c in candidates:
        c = c.strip().lstrip("%")
        # XLA names a fusion's kernel after the instruction with '_' for '.': fusion_12 for fusion.12.
        for name in (c, re.sub(r"_(\d+)$", r".\1", c)):
            if name in phases_by_instruction:
                return phases_by_instruction[name]
    if "tf_op" in args:  # the op_name path itself, where the trace has it
        return phase_of_path(str(args["tf_op"]), phases)
    return "unattributed"


def read_trace(log_dir: str) -> dict:
    """The newest ``*.trace.json.gz`` under ``log_dir`` as a dict."""
    paths = glob.glob(os.path.join(log_dir, "plugins", "profile", "*", "*.trace.json.gz"))
    if not paths:
        raise FileNotFoundError(f"no trace.json.gz under {log_dir}")
    with gzip.open(max(paths, key=os.path.getmtime)) as f:
        return json.load(f)


def device_kernels(trace: dict) -> list[dict]:
    """Complete events on device stream lines: ``{name, ts, dur, args}`` (us).

    A GPU device's process holds stream lines (one event per kernel or copy)
    and derived lines ("XLA Ops", "XLA Modules") that repeat the same time;
    only the stream lines are kept so that nothing is counted twice.
    """
    events = trace.get("traceEvents", [])
    devices = {e["pid"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"
               and "/device:" in str(e.get("args", {}).get("name", "")) and "CPU" not in e["args"]["name"]}
    threads = {(e["pid"], e["tid"]): str(e.get("args", {}).get("name", "")) for e in events
               if e.get("ph") == "M" and e.get("name") == "thread_name"}
    on_device = [e for e in events if e.get("ph") == "X" and e.get("pid") in devices]
    streams = [e for e in on_device if "stream" in threads.get((e["pid"], e.get("tid")), "").lower()]
    if streams or not on_device:
        return streams
    # Unknown line names: keep every line but the derived per-module one.
    return [e for e in on_device if "module" not in threads.get((e["pid"], e.get("tid")), "").lower()]


def busy_time(kernels: list[dict]) -> float:
    """Length of the union of the kernels' intervals (us)."""
    spans = sorted((k["ts"], k["ts"] + k["dur"]) for k in kernels)
    total, end = 0.0, -float("inf")
    for a, b in spans:
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def hlo_op(kernel: dict) -> str:
    args = kernel.get("args", {})
    for key in ("hlo_op", "long_name", "tf_op", "name"):
        if key in args:
            return str(args[key])[:110]
    return ""


def time_then_trace(step, state, log_dir: str) -> tuple:
    """``(state, seconds, kernels)``: ``step(state) -> state`` run once timed, then once traced into ``log_dir``."""
    t0 = time.perf_counter()
    state = jax.block_until_ready(step(state))
    seconds = time.perf_counter() - t0
    jax.profiler.start_trace(log_dir)
    state = jax.block_until_ready(step(state))
    jax.profiler.stop_trace()
    return state, seconds, device_kernels(read_trace(log_dir))


def profile(algo: str, delay: str, seeds: int, n: int, hidden, log_dir: str, top: int) -> dict:
    fn, states, keys, compile_s, window = bench_update.compiled_updates(algo, delay, n, seeds, 256, hidden)
    cost = fn.cost_analysis() or {}
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    states = jax.block_until_ready(fn(states, keys))
    _, wall, kernels = time_then_trace(lambda s: fn(s, keys), states, log_dir)
    wall /= n
    r = summarise(kernels, phase_of_instructions(fn.as_text()), n, top)
    return {"algo": algo, "seeds": seeds, "window": window, "updates": n, "compile_s": compile_s,
            "wall_us_per_update": wall * 1e6, **r,
            # XLA counts a while loop's body once: these are for the whole loop body.
            "xla_flops_loop_body": cost.get("flops"), "xla_bytes_loop_body": cost.get("bytes accessed")}


def profile_iteration(algo: str, delay: str, num_envs: int, upd: int, iters: int, log_dir: str, top: int,
                      seeds: int = 1) -> dict:
    """The trainer's whole iteration (env step, buffer insert, ``upd`` updates) as the trainer runs it.

    ``seeds`` runs are vmapped (``num_envs`` envs each), as ``--seeds`` trains them.

    Compiles a chunk of ``iters`` iterations of the benchmark's hopper run
    (``bench.bench_config``: batch 256, 3 x 256, 1e6 buffer) as
    ``bench.start_run`` starts it (init holds the warm-up), runs two chunks
    untimed (start-up counts building, init, compilation and both), times the
    third and traces the fourth. Per-iteration numbers are the chunk's divided
    by ``iters``.
    """
    import bench

    cfg = bench.bench_config({"hidden": (256, 256, 256), "buffer": 1_000_000, "unroll": 1}, algo, delay,
                             num_envs, upd, seeds)
    t0 = time.perf_counter()
    state, run, _, _ = bench.start_run(cfg, seeds, iters)
    state = jax.block_until_ready(run(state)[0])  # a second untimed chunk before the timed one
    startup = time.perf_counter() - t0
    _, wall, kernels = time_then_trace(lambda s: run(s)[0], state, log_dir)
    wall /= iters
    r = summarise(kernels, phase_of_instructions(run.as_text()), iters, top)
    return {"algo": algo, "delay": delay, "seeds": seeds, "num_envs": num_envs, "updates_per_step": upd,
            "iterations": iters,
            "startup_s": startup, "wall_ms_per_iteration": wall * 1e3, **r}


def summarise(kernels: list[dict], by_instruction: dict[str, str], n: int, top: int) -> dict:
    """Kernel time per phase and the top kernels, each per ``n`` (updates or iterations), in us."""
    phases = collections.Counter()
    by_name = collections.defaultdict(lambda: [0.0, 0, ""])
    for k in kernels:
        phases[kernel_phase(k, by_instruction)] += k["dur"]
        entry = by_name[k["name"]]
        entry[0] += k["dur"]
        entry[1] += 1
        entry[2] = entry[2] or hlo_op(k)
    ranked = sorted(by_name.items(), key=lambda kv: -kv[1][0])[:top]
    return {"busy_us": busy_time(kernels) / n if kernels else None,
            "kernel_us": sum(k["dur"] for k in kernels) / n if kernels else None,
            "kernels": len(kernels) / n if kernels else None,
            # Kernel time (us) per n of each named-scope phase, largest first.
            "phases": {p: t / n for p, t in phases.most_common()},
            # HLO instructions (fused computations' included) per phase: what CPU can say.
            "hlo_instructions": dict(collections.Counter(by_instruction.values()).most_common()),
            "top": [{"kernel": name[:90], "us": t / n, "calls": c / n, "hlo": op}
                    for name, (t, c, op) in ranked]}


def print_phases(r: dict, per: str) -> None:
    if r["phases"]:
        total = sum(r["phases"].values())
        print(f"| phase | kernel us/{per} | share |\n|---|---|---|")
        for phase, us in r["phases"].items():
            print(f"| {phase} | {us:.1f} | {us / total:.0%} |")
        if r["phases"].get("unattributed", 0) > 0.2 * total:
            print("(much unattributed: kernels in CUDA graphs may not name their HLO op; "
                  "try XLA_FLAGS=--xla_gpu_enable_command_buffer=)")
    else:
        print("| phase | HLO instructions |\n|---|---|")
        for phase, count in r["hlo_instructions"].items():
            print(f"| {phase} | {count} |")
    if r["top"]:
        print(f"| kernel | us/{per} | calls/{per} | HLO op |\n|---|---|---|---|")
        for t in r["top"]:
            print(f"| {t['kernel']} | {t['us']:.1f} | {t['calls']:.1f} | {t['hlo']} |")
    else:
        print("(no device kernel events in the trace: a CPU run)")


def fmt(x, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", default="d2ac")
    p.add_argument("--delay", default="uniform")
    p.add_argument("--seeds", default="1,8")
    p.add_argument("--updates", type=int, default=200)
    p.add_argument("--hidden", default="256,256,256")
    p.add_argument("--top", type=int, default=15)
    p.add_argument("--iteration", metavar="ENVSxUPDATES",
                   help="also profile the trainer's whole iteration at this size per seed (e.g. 4096x204)")
    p.add_argument("--iterations", type=int, default=20, help="iterations per chunk for --iteration")
    p.add_argument("--iteration-seeds", type=int, default=1, help="vmapped seeds for --iteration")
    p.add_argument("--trace-dir", help="keep the raw traces here (default: a temporary folder)")
    p.add_argument("--json")
    args = p.parse_args(argv)
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({dev.platform}), jax {jax.__version__}, matmul precision "
          f"{jax.config.jax_default_matmul_precision or 'default'}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    results = []
    for seeds in map(int, args.seeds.split(",")) if args.seeds else ():
        log_dir = os.path.join(args.trace_dir, f"{args.algo}_{seeds}") if args.trace_dir else tempfile.mkdtemp()
        r = profile(args.algo, args.delay, seeds, args.updates, [int(h) for h in args.hidden.split(",")], log_dir,
                    args.top)
        results.append(r)
        print(f"\n## {args.algo}, {args.delay} (window {r['window']}), {seeds} seed(s), {args.updates} updates")
        print(f"wall {r['wall_us_per_update']:.0f} us/update; device busy {fmt(r['busy_us'], '.0f')} us; "
              f"kernel time {fmt(r['kernel_us'], '.0f')} us; {fmt(r['kernels'], '.1f')} kernels/update; "
              f"XLA loop body: {fmt(r['xla_flops_loop_body'], '.3g')} flop, "
              f"{fmt(r['xla_bytes_loop_body'], '.3g')} bytes")
        print_phases(r, "update")
    if args.iteration:
        num_envs, upd = map(int, args.iteration.lower().split("x"))
        log_dir = os.path.join(args.trace_dir, f"{args.algo}_iteration") if args.trace_dir else tempfile.mkdtemp()
        r = profile_iteration(args.algo, args.delay, num_envs, upd, args.iterations, log_dir, args.top,
                              args.iteration_seeds)
        results.append(r)
        print(f"\n## {args.algo}, {args.delay}, {args.iteration_seeds} seed(s), the trainer's iteration at {num_envs} "
              f"envs x {upd} updates per seed "
              f"({args.iterations} iterations a chunk; start-up {r['startup_s']:.0f} s)")
        print(f"wall {r['wall_ms_per_iteration']:.2f} ms/iteration; device busy {fmt(r['busy_us'], '.0f')} us; "
              f"kernel time {fmt(r['kernel_us'], '.0f')} us; {fmt(r['kernels'], '.0f')} kernels/iteration")
        print_phases(r, "iteration")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
