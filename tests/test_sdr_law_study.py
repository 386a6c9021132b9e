"""experiments/sdr_law_study.py's command-line pieces: variant labels, layouts and run directories."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import sdr_law_study  # noqa: E402

from d2ac_jax.train import Schedule, build_parser, resolve_config  # noqa: E402


def test_variants_take_an_optional_return():
    got = sdr_law_study.parse_variants("send/fallback, arrival/drop/nstep,hindsight/fallback/single")
    assert got == ["send/fallback", "arrival/drop/nstep", "hindsight/fallback"]
    for bad in ("send", "send/keep", "arrival/fallback/sum", "send/fallback/nstep/x"):
        with pytest.raises(SystemExit, match="LAW/HANDLING"):
            sdr_law_study.parse_variants(bad)


@pytest.mark.parametrize("layout", ["4096x204", "1024x51", "256x13", "4096x51"])
def test_layouts_train_ten_chunks_of_about_the_same_updates(layout):
    flags = sdr_law_study.layout_flags(layout)
    args = build_parser().parse_args(["--env", "hopper", "--delays", ",".join(sdr_law_study.DELAYS), *flags])
    cfg = resolve_config(args)
    n, u = (int(x) for x in layout.split("x"))
    assert (cfg.num_envs, cfg.updates_per_step) == (n, u)
    sched = Schedule.of(cfg)
    assert sched.total_iterations == 10 * sched.chunk_iterations
    assert abs(sched.updates(sched.total_iterations) - sdr_law_study.UPDATES) <= 5 * u
    assert cfg.eval_every == sched.chunk_iterations * n  # one evaluation per chunk


def test_run_directories_name_other_layouts():
    assert sdr_law_study.run_dir("o", "hopper", "send/fallback") == os.path.join("o", "hopper_send_fallback")
    suffix = sdr_law_study.run_suffix("1024x51", "lr3e-4")
    assert sdr_law_study.run_dir("o", "hopper", "arrival/fallback/nstep", suffix) == \
        os.path.join("o", "hopper_arrival_fallback_nstep_1024x51_lr3e-4")
    assert sdr_law_study.run_suffix(sdr_law_study.LAYOUT, "") == ""
    with pytest.raises(SystemExit, match="--tag"):
        sdr_law_study.run_suffix("1024x51", "a_b")
    with pytest.raises(SystemExit, match="NxU"):
        sdr_law_study.layout_flags("1024")


def test_a_layout_whose_warm_up_outlasts_a_chunk_is_refused():
    # 64 envs: 157 warm-up vector steps; 1000 updates each: chunks of 20 iterations.
    with pytest.raises(SystemExit, match="warm-up"):
        sdr_law_study.layout_flags("64x1000")
