"""experiments/bench_update.py times the learner on synthetic batches: each batch must hold what
the learner reads, for the default target (``hindsight`` reads ``action_lag``) and the
state-augmented baselines (``history``), or the benchmark (``make bench``) breaks."""

import os
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))
import bench_update  # noqa: E402

from d2ac_jax.config import TrainConfig  # noqa: E402


@pytest.mark.parametrize("algo, law", [("d2ac", None), ("d2ac", "send"), ("sac_aug", None), ("bpql", None)])
def test_updates_run_on_the_synthetic_batch_and_move_the_critic(algo, law):
    fn, states, keys, _, window = bench_update.compiled_updates(algo, "uniform", 2, 1, 8, [8], obs=3, act=2,
                                                                law=law)
    before = jax.tree.map(np.asarray, states.critic_params)
    after = fn(states, keys)
    assert window == TrainConfig(algo=algo, obs_delay="uniform").window
    moved = [np.max(np.abs(np.asarray(a) - b)) for a, b in zip(jax.tree.leaves(after.critic_params),
                                                                jax.tree.leaves(before))]
    assert max(moved) > 0 and all(np.all(np.isfinite(x)) for x in jax.tree.leaves(after.critic_params))


def test_the_credit_return_is_refused_in_one_line():
    cfg = TrainConfig(obs_delay="uniform", sdr_return="credit", sdr_input="in_flight").agent(3, 2)
    with pytest.raises(ValueError, match="read a real env's rows"):
        bench_update.synthetic_batch(jax.random.PRNGKey(0), 4, 14, 3, 2, cfg)


def test_an_unknown_law_is_one_error_line(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["bench_update.py", "--laws", "hindsight,sned"])
    with pytest.raises(SystemExit) as e:
        bench_update.main()
    assert e.value.code == 2 and "--laws: unknown 'sned'" in capsys.readouterr().err
