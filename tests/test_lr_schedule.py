"""``lr_schedule``: the critic's and policy's learning rates fall linearly to 0 at the run's last update."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import delays
from d2ac_jax.agents import make_update
from d2ac_jax.agents.actor_critic import make_agent
from d2ac_jax.config import AgentConfig, ConfigError, TrainConfig

OBS, ACT, T = 3, 2, 8  # T: critic updates the schedule spans (policy_delay 2: 4 policy steps)


def _batch(window: int):
    rng = np.random.default_rng(0)
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    b = 16
    return {"obs": f(rng.normal(size=(b, window, OBS))), "action": f(rng.uniform(-1, 1, (b, window, ACT))),
            "reward": f(rng.normal(size=(b, window))), "terminal": f(np.zeros((b, window))),
            "episode_end": f(np.zeros((b, window))), "next_obs": f(rng.normal(size=(b, window, OBS)))}


def _updates(schedule: str, n: int):
    """The states before and after each of ``n`` d2ac updates on one fixed batch."""
    config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), lr_schedule=schedule,
                         schedule_updates=T, critic_lr=1e-2, policy_lr=1e-2, sdr_law="send")
    pmf = jnp.asarray(delays.get("gamma").pmf, jnp.float32)
    batch = _batch(len(pmf))
    update = jax.jit(make_update(config))
    states = [jax.jit(make_agent(config).init)(jax.random.key(0), pmf)]
    for i in range(n):
        states.append(update(states[-1], batch, jax.random.key(i))[0])
    return states


@pytest.fixture(scope="module")
def runs():
    return {s: _updates(s, T + 2) for s in ("constant", "linear")}


def _delta(a, b, name):
    return [np.asarray(y) - np.asarray(x) for x, y in zip(jax.tree.leaves(getattr(a, name)),
                                                           jax.tree.leaves(getattr(b, name)))]


def test_the_first_critic_step_is_the_constant_rate_s(runs):
    const, lin = runs["constant"], runs["linear"]
    for x, y in zip(_delta(const[0], const[1], "critic_params"), _delta(lin[0], lin[1], "critic_params")):
        np.testing.assert_allclose(y, x, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("part, steps", [("critic", T), ("policy", T // 2)])
def test_step_k_moves_by_the_rate_one_minus_k_over_its_span(runs, part, steps):
    # From a fresh Adam (its first, bias-corrected step is lr * sign(g) up to eps) and the
    # schedule's count set to k, every parameter must move by lr * (1 - k / span): the critic's
    # span is the run's T updates, the policy's T / policy_delay of its own steps.
    config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), lr_schedule="linear",
                         schedule_updates=T, critic_lr=1e-2, policy_lr=1e-2, sdr_law="send")
    agent = make_agent(config)
    fresh = runs["linear"][0]
    batch = _batch(fresh.pmf.shape[0])
    step = jax.jit(agent.critic_step if part == "critic" else agent.actor_step)
    for k in (0, steps // 2, steps - 1):
        adam, schedule = getattr(fresh, f"{part}_opt")
        state = fresh.replace(**{f"{part}_opt": (adam, schedule._replace(count=jnp.asarray(k, jnp.int32)))})
        after, _ = step(state, batch, jax.random.key(5))
        moved = np.concatenate([d.ravel() for d in _delta(state, after, f"{part}_params")])
        big = np.abs(moved) > 1e-6
        assert big.mean() > 0.5
        np.testing.assert_allclose(np.abs(moved[big]), 1e-2 * (1 - k / steps), rtol=2e-2)


def test_after_T_updates_the_critic_and_policy_stand_still_and_the_temperature_moves(runs):
    lin, const = runs["linear"], runs["constant"]
    end, later = lin[T], lin[T + 2]  # T + 1 is a critic step, T + 2 a critic and policy step
    for name in ("critic_params", "policy_params"):
        assert all(np.all(d == 0) for d in _delta(end, later, name)), name
        assert any(np.any(d != 0) for d in _delta(const[T], const[T + 2], name)), name
    assert float(later.log_alpha) != float(end.log_alpha)
    # before T both still move
    assert any(np.any(d != 0) for d in _delta(lin[T - 2], lin[T], "policy_params"))


def test_the_run_gives_the_schedule_its_update_count():
    cfg = TrainConfig(env="point", algo="sac", num_envs=10, updates_per_step=3, total_steps=1000,
                      warmup_steps=100, log_every=200, lr_schedule="linear", buffer_size=1000, batch_size=8)
    # warm-up 10 vector steps (100 env steps), then ceil(900 / 10) = 90, rounded up to chunks of
    # 200 / 10 = 20 vector steps: 100 vector steps of 3 updates
    assert cfg.total_iterations == 100
    assert cfg.agent(4, 2).schedule_updates == 300


def test_bad_values_are_refused_by_name():
    with pytest.raises(ConfigError, match="lr_schedule: unknown 'cosine'"):
        TrainConfig(env="point", lr_schedule="cosine")
    with pytest.raises(ConfigError, match="lr_schedule: linear needs"):
        AgentConfig(obs_size=OBS, action_size=ACT, lr_schedule="linear")


def test_a_delay_sweep_schedules_the_programs_updates_whatever_its_order():
    # constant:1 alone would warm up 5 vector steps (100 / 20 envs), constant:10 11 (its window):
    # the program warms up 11 for both, then trains ceil((1000 - 220) / 20) = 39, rounded up to
    # chunks of 10: 40 vector steps of 1 update.
    from d2ac_jax.train import Schedule
    from d2ac_jax.trainer import make_train

    for sweep in (("constant:1", "constant:10"), ("constant:10", "constant:1")):
        cfg = TrainConfig(env="point", algo="d2ac", delay_sweep=sweep, num_envs=20, warmup_steps=100,
                          total_steps=1000, log_every=200, lr_schedule="linear", buffer_size=2000, batch_size=8,
                          hidden=(8,))
        sched = Schedule.of(cfg)
        assert sched.updates(sched.total_iterations) == 40
        assert make_train(cfg).agent_config.schedule_updates == 40, sweep


def test_a_run_that_ends_in_its_warm_up_gets_the_warm_up_error_not_the_schedules(tmp_path):
    from d2ac_jax.train import main

    code = main(["--env", "point", "--total-steps", "100", "--set", "warmup_steps=1000", "--set",
                 "buffer_size=2000", "--set", "lr_schedule=linear", "--out", str(tmp_path / "run"), "--dry-run"])
    assert code == 2
