"""Tests of the delayed environments (d2ac_jax.envs).

Most tests drive ``CounterEnv``: its observation is ``[n, applied_action]`` with
``n`` the inner step count (= the production index of the observation while
the inner env runs) and its reward at inner step ``n`` is ``n``. The agent sends
``a_t = t + 1`` at agent step ``t``, so every applied action names the step it
was sent at. Expectations come from hand computation, from an unbounded-history
NumPy simulation of the newest-arrival rules written here, or from properties;
never from outputs of the code under test.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax.envs import CounterEnv, DelayedEnv, make_env


def counter_env(obs_delay="none", action_delay="none", episode_length=1000, terminate_at=None):
    return DelayedEnv(EpisodeWrapper(CounterEnv(1, terminate_at), episode_length, 1),
                      obs_delay=obs_delay, action_delay=action_delay)


def rollout_fn(env: DelayedEnv, num_envs: int, steps: int):
    """A jitted ``key -> records`` with records ``[num_envs, steps, ...]``.

    Row ``t`` is what the agent got after sending ``a_t = t + 1`` (so at agent
    time ``now = t + 1``). ``d_obs``/``d_act`` are the delays the env drew for
    the observation produced at ``now`` and the action sent at ``t``, read from
    the arrival times stored in the queues.
    """
    lo = env.obs_delay.max_delay + 1
    la = env.action_delay.max_delay + 1

    def one(key):
        s0 = env.reset(key)

        def body(s, t):
            s = env.step(s, jnp.full((1,), t + 1.0))
            q = s.queues
            rec = dict(
                obs=s.obs, reward=s.reward, done=s.done, age=s.info["obs_age"],
                applied=s.info["applied_action"][0], terminated=s.info["terminated"],
                truncated=s.info["truncated"], history=s.info["action_history"][:, 0],
                steps=s.info["steps"],
                d_obs=q.arrival[(t + 1) % lo] - (t + 1), d_act=q.action_arrival[t % la] - t,
            )
            return s, rec

        _, recs = jax.lax.scan(body, s0, jnp.arange(steps))
        return s0, recs

    return jax.jit(lambda key: jax.vmap(one)(jax.random.split(key, num_envs)))


def to_np(tree):
    return jax.tree.map(np.asarray, tree)


def reference(d_obs, d_act, end):
    """Unbounded-history simulation of the documented rules, for one env.

    Args:
      d_obs: [T] delay of the observation produced at m = 1..T (index m - 1).
      d_act: [T] delay of the action sent at t = 0..T-1.
      end: inner step count at which the inner env ends.
    """
    T = len(d_obs)
    m = np.arange(T + 1)
    arrival = np.concatenate([[0], m[1:] + d_obs])  # the reset obs (m = 0) is there at once
    now = np.arange(1, T + 1)[:, None]
    ok = (m[None, :] <= now) & (arrival[None, :] <= now)
    shown = np.where(ok, m[None, :], -1).max(axis=1)  # newest produced that has arrived

    s = np.arange(T)
    t = s[:, None]
    ok_a = (s[None, :] <= t) & (s[None, :] + d_act[None, :] <= t)
    src = np.where(ok_a, s[None, :], -1).max(axis=1)  # newest sent that has arrived, -1: none
    applied = np.where(src >= 0, src + 1.0, 0.0)

    n = np.minimum(shown, end)  # the env is frozen after `end`: re-sends its last obs
    obs_action = np.where(n >= 1, applied[np.maximum(n - 1, 0)], 0.0)
    cum = n * (n + 1) / 2.0
    reward = np.diff(np.concatenate([[0.0], cum]))
    return dict(shown=shown, n=n, obs_action=obs_action, reward=reward, age=now[:, 0] - shown,
                applied=applied, done=(shown >= end).astype(np.float32))


# ------------------------------------------------------------ constant delays


@pytest.mark.parametrize("ko,ka", [(0, 0), (3, 0), (0, 2), (4, 3)])
def test_constant_delays_exact(ko, ka):
    T = 14
    env = counter_env(f"constant:{ko}", f"constant:{ka}")
    s0, r = to_np(rollout_fn(env, 2, T)(jax.random.PRNGKey(ko * 10 + ka)))
    np.testing.assert_array_equal(s0.obs, np.zeros((2, 2)))
    now = np.arange(1, T + 1)
    m = np.maximum(now - ko, 0)  # produced at max(now - K, 0)
    t = now - 1
    for e in range(2):
        np.testing.assert_array_equal(r["obs"][e, :, 0], m)
        np.testing.assert_array_equal(r["age"][e], np.minimum(now, ko))
        # Applied at step t: a_{t-Ka} = t - Ka + 1, zeros before anything arrived.
        np.testing.assert_array_equal(r["applied"][e], np.where(t >= ka, t - ka + 1, 0))
        # Obs produced at m >= 1 carries the action applied at step m - 1.
        np.testing.assert_array_equal(r["obs"][e, :, 1], np.where(m - 1 >= ka, m - ka, 0) * (m >= 1))
        np.testing.assert_array_equal(r["reward"][e], np.where(now > ko, now - ko, 0))
        np.testing.assert_array_equal(r["done"][e], np.zeros(T))
        np.testing.assert_array_equal(r["d_obs"][e], np.full(T, ko))
        np.testing.assert_array_equal(r["d_act"][e], np.full(T, ka))
        np.testing.assert_array_equal(r["steps"][e], now)


# ------------------------------------------------------------- random delays

# (obs delay, action delay, episode_length, terminate_at, steps, expected end kind)
RANDOM_CASES = {
    "terminate": ("uniform", "gamma", 1000, 25, 60, "terminated"),
    "truncate": ("double_gaussian", "uniform", 20, None, 50, "truncated"),
    "both_same_step": ("gamma", "double_gaussian", 15, 15, 40, "terminated"),
}


@pytest.fixture(scope="module", params=sorted(RANDOM_CASES))
def random_run(request):
    obs_d, act_d, ep_len, term_at, T, kind = RANDOM_CASES[request.param]
    env = counter_env(obs_d, act_d, ep_len, term_at)
    N = 64
    s0, r = to_np(rollout_fn(env, N, T)(jax.random.PRNGKey(7)))
    end = min(ep_len, term_at) if term_at is not None else ep_len
    refs = [reference(r["d_obs"][e], r["d_act"][e], end) for e in range(N)]
    ref = {k: np.stack([x[k] for x in refs]) for k in refs[0]}
    return dict(env=env, r=r, ref=ref, end=end, kind=kind, T=T, N=N)


def test_random_delays_match_reference_simulation(random_run):
    """The ring buffers pick exactly what an unbounded queue would."""
    r, ref = random_run["r"], random_run["ref"]
    np.testing.assert_array_equal(r["obs"][..., 0], ref["n"])
    np.testing.assert_array_equal(r["obs"][..., 1], ref["obs_action"])
    np.testing.assert_array_equal(r["age"], ref["age"])
    np.testing.assert_array_equal(r["reward"], ref["reward"])
    np.testing.assert_array_equal(r["done"], ref["done"])
    live = np.arange(random_run["T"])[None, :] < random_run["end"]  # applied means something
    np.testing.assert_array_equal(np.where(live, r["applied"], 0), np.where(live, ref["applied"], 0))


def test_drawn_delays_follow_their_pmfs(random_run):
    env, r = random_run["env"], random_run["r"]
    for key, d in (("d_obs", env.obs_delay), ("d_act", env.action_delay)):
        x = r[key].reshape(-1)
        assert x.min() >= d.min_delay and x.max() <= d.max_delay
        assert np.all(d.pmf[x] > 0)
        freq = np.bincount(x, minlength=len(d.pmf)) / x.size
        np.testing.assert_allclose(freq, d.pmf, atol=5 * np.sqrt(0.25 / x.size))


def test_rewards_conserved(random_run):
    r, end = random_run["r"], random_run["end"]
    assert np.all(r["done"][:, -1] == 1), "terminal observation must have arrived by the last step"
    inner_total = end * (end + 1) / 2  # sum of n for n = 1..end
    np.testing.assert_array_equal(r["reward"].sum(axis=1), np.full(random_run["N"], inner_total))
    assert np.all(r["reward"] >= 0)
    # With random delays some observations are skipped (a reward brings several along).
    assert np.any(r["reward"] > r["obs"][..., 0])


def test_terminal_observation_arrives_and_done_once(random_run):
    r, end, kind = random_run["r"], random_run["end"], random_run["kind"]
    n = r["obs"][..., 0]
    for e in range(random_run["N"]):
        first = int(np.argmax(r["done"][e]))
        assert r["done"][e, first] == 1
        assert np.all(r["done"][e, :first] == 0) and np.all(r["done"][e, first:] == 1)
        assert n[e, first] == end and np.all(n[e, :first] < end)  # shown obs is the terminal one
        flag, other = (r["terminated"], r["truncated"]) if kind == "terminated" else (r["truncated"], r["terminated"])
        np.testing.assert_array_equal(flag[e], r["done"][e])  # the flag travels with the obs
        np.testing.assert_array_equal(other[e], np.zeros(random_run["T"]))
        # After the end nothing new is produced: rewards stop, the obs stays terminal.
        assert np.all(r["reward"][e, first + 1:] == 0) and np.all(n[e, first:] == end)


def test_ages_never_go_backwards(random_run):
    env, r, end = random_run["env"], random_run["r"], random_run["end"]
    n = r["obs"][..., 0]
    assert np.all(np.diff(n, axis=1) >= 0)  # production index read from the obs
    now = np.arange(1, random_run["T"] + 1)[None, :]
    produced = now - r["age"]
    assert np.all(np.diff(produced, axis=1) >= 0)
    np.testing.assert_array_equal(np.minimum(produced, end), n)  # age agrees with the content
    assert np.all(r["age"] >= np.minimum(env.obs_delay.min_delay, now))
    assert np.all(r["age"] <= env.obs_delay.max_delay)


def test_action_side_random_delays(random_run):
    env, r = random_run["env"], random_run["r"]
    T = random_run["T"]
    t = np.arange(T)[None, :]
    sent = r["applied"] - 1  # a_s = s + 1; -1: nothing has arrived yet (zeros applied)
    assert np.all(sent == np.round(sent)) and np.all(sent >= -1)
    assert np.all(sent <= t - env.action_delay.min_delay)  # only actions already sent and arrived
    assert np.all(np.diff(sent, axis=1) >= 0)  # the sent time never decreases
    ma = env.action_delay.max_delay
    assert np.all(sent[:, ma:] >= t[:, ma:] - ma)  # older than the max delay: surely arrived
    assert np.all(sent[:, : env.action_delay.min_delay] == -1)
    # action_history: the last M sent actions, oldest first (zeros before step 0).
    M = env.history_length
    assert M == env.obs_delay.max_delay + ma
    expected = t[..., None] + 1 - (M - 1 - np.arange(M))[None, None, :]
    np.testing.assert_array_equal(r["history"], np.broadcast_to(np.maximum(expected, 0), r["history"].shape))


def test_total_delay_is_the_convolution_of_the_two(random_run):
    """The env's total-delay pmf is obs * action delay (NumPy convolution), and the sums of the
    delays it drew follow it."""
    env, r = random_run["env"], random_run["r"]
    want = np.convolve(np.asarray(env.obs_delay.pmf, np.float64), np.asarray(env.action_delay.pmf, np.float64))
    got = np.asarray(env.total_delay.pmf, np.float64)
    n = max(len(want), len(got))
    want, got = np.pad(want, (0, n - len(want))), np.pad(got, (0, n - len(got)))
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert env.total_delay.mean == pytest.approx(env.obs_delay.mean + env.action_delay.mean)
    drawn = (r["d_obs"] + r["d_act"]).reshape(-1)
    freq = np.bincount(drawn, minlength=n)[:n] / drawn.size
    np.testing.assert_allclose(freq, want, atol=5 * np.sqrt(0.25 / drawn.size))


def test_done_at_reset_flags_and_shapes():
    env = counter_env("gamma", "uniform")
    s = env.reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (2,) and float(s.reward) == 0 and float(s.done) == 0
    assert s.info["action_history"].shape == (6 + 13, 1)
    assert s.queues.obs.shape == (7, 2) and s.queues.actions.shape == (14, 1)
    assert int(s.info["obs_age"]) == 0 and int(s.info["steps"]) == 0


class _MutatingCounter(CounterEnv):
    """Updates ``state.metrics`` in place, as brax's MuJoCo envs do."""

    def reset(self, rng):
        return super().reset(rng).replace(metrics={"n": jnp.zeros(())})

    def step(self, state, action):
        new = super().step(state, action)
        state.metrics.update(n=new.pipeline_state.astype(jnp.float32))
        return new


def test_inner_env_frozen_after_end_even_if_it_mutates_state():
    env = DelayedEnv(_MutatingCounter(terminate_at=2), obs_delay="constant:1")
    s0 = env.reset(jax.random.PRNGKey(0))
    s1 = env.step(s0, jnp.ones(1))  # eager: must not alter s0
    assert float(s0.inner.metrics["n"]) == 0.0 and float(s1.inner.metrics["n"]) == 1.0
    step = jax.jit(env.step)
    s = s1
    for _ in range(4):
        s = step(s, jnp.ones(1))
    assert int(s.inner.pipeline_state) == 2 and float(s.inner.metrics["n"]) == 2.0
    assert float(s.done) == 1 and float(s.obs[0]) == 2


# ------------------------------------------------------ age distribution


def survival(pmf):
    """P(age > a) = prod_{s<=a} (1 - F(s)), independently of the module."""
    return np.cumprod(1.0 - np.minimum(np.cumsum(pmf), 1.0))


@pytest.fixture(scope="module", params=[("gamma", "uniform"), ("uniform", "gamma")])
def big_run(request):
    """1024 counter envs under vmap inside one lax.scan, through make_env."""
    obs_d, act_d = request.param
    N, T = 1024, 200
    env = make_env("counter", obs_delay=obs_d, action_delay=act_d, episode_length=1000, num_envs=N)

    @jax.jit
    def run(key):
        s = env.reset(key)

        def body(s, t):
            s = env.step(s, jnp.full((N, 1), t + 1.0))
            return s, (s.obs, s.reward, s.done, s.info["obs_age"], s.info["applied_action"][:, 0])

        return jax.lax.scan(body, s, jnp.arange(T))

    state, recs = run(jax.random.PRNGKey(3))
    return env, to_np(recs), N, T


def test_vmap_scan_shapes_and_finiteness(big_run):
    env, (obs, reward, done, age, applied), N, T = big_run
    assert obs.shape == (T, N, 2) and reward.shape == (T, N) and done.shape == (T, N)
    assert age.shape == (T, N) and age.dtype == np.int32
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    assert np.all(done == 0)
    # Every env has its own delay stream.
    assert len({tuple(age[:, e]) for e in range(N)}) > N // 2


def test_seen_age_distribution(big_run):
    env, (obs, reward, done, age, applied), N, T = big_run
    burn = env.obs_delay.max_delay + env.action_delay.max_delay + 2
    for dist, ages in ((env.obs_delay, age[burn:]), (env.action_delay, None)):
        if ages is None:  # action side: age of the applied action = t - sent time
            t = np.arange(T)[:, None]
            ages = (t - (applied - 1))[burn:]
        expected = survival(dist.pmf)
        a = np.arange(dist.max_delay + 1)
        empirical = (ages.reshape(-1)[:, None] > a[None, :]).mean(axis=0)
        np.testing.assert_allclose(empirical, expected, atol=0.015)
        assert ages.mean() == pytest.approx(dist.seen_age_mean(), abs=0.05)
        # Not the pmf itself: the newest arrival is younger than a fresh draw.
        assert ages.mean() < dist.mean - 0.1
    if env.obs_delay.name == "gamma":
        assert age[burn:].mean() == pytest.approx(1.85, abs=0.05)  # documented
    if env.obs_delay.name == "uniform":
        assert age[burn:].mean() == pytest.approx(4.21, abs=0.05)


# -------------------------------------------------------------- auto reset


@pytest.fixture(scope="module")
def autoreset_run():
    N, T, L = 64, 70, 7
    env = make_env("counter", obs_delay="uniform", action_delay="gamma", episode_length=L, num_envs=N)

    @jax.jit
    def run(key):
        s = env.reset(key)

        def body(s, t):
            s = env.step(s, jnp.full((N, 1), t + 1.0))
            q = s.env.queues
            fresh = dict(produced=q.produced, arrival=q.arrival, action_sent=q.action_sent,
                         action_arrival=q.action_arrival, actions=q.actions, qobs=q.obs,
                         cum_reward=q.cum_reward, t=q.t, shown=q.shown_cum_reward,
                         inner_cum=q.inner_cum_reward, inner_n=s.env.inner.pipeline_state,
                         inner_steps=s.env.inner.info["steps"], history=s.info["action_history"])
            return s, (s.obs, s.reward, s.done, s.info["final_obs"], s.info["truncated"],
                       s.info["terminated"], s.info["obs_age"], s.info["steps"], fresh)

        return jax.lax.scan(body, s, jnp.arange(T))

    s0 = env.reset(jax.random.PRNGKey(11))
    _, recs = run(jax.random.PRNGKey(11))
    return env, to_np(s0), to_np(recs), N, T, L


def test_autoreset_clears_queues(autoreset_run):
    env, s0, (obs, reward, done, final_obs, trunc, term, age, steps, q), N, T, L = autoreset_run
    d = done > 0
    assert d.sum() >= N * 2  # several episodes per env
    # At a done step: the shown obs is the reset obs, final_obs the terminal one.
    np.testing.assert_array_equal(obs[d], np.broadcast_to(s0.obs[0], obs[d].shape))
    assert np.all(final_obs[d][:, 0] == L) and np.all(trunc[d] == 1) and np.all(term[d] == 0)
    np.testing.assert_array_equal(final_obs[~d], obs[~d])
    # Queues, physics and action history are fresh (as after reset).
    assert np.all(q["produced"][d] == 0) and np.all(q["arrival"][d] == 0)
    assert np.all(q["action_sent"][d] == -1) and np.all(q["action_arrival"][d] == -1)
    for k in ("actions", "qobs", "cum_reward", "t", "shown", "inner_cum", "inner_n", "inner_steps", "history"):
        assert np.all(q[k][d] == 0), k
    assert np.all(steps[d] == 0) and np.all(age[d] == 0)


def test_autoreset_episodes_independent(autoreset_run):
    env, s0, (obs, reward, done, final_obs, trunc, term, age, steps, q), N, T, L = autoreset_run
    for e in range(N):
        ends = np.flatnonzero(done[:, e])
        starts = np.concatenate([[0], ends + 1])
        for a, b in zip(starts[:-1], ends):
            # Each complete episode brings exactly the inner reward 1 + ... + L.
            assert reward[a : b + 1, e].sum() == L * (L + 1) / 2
            seg = obs[a:b, e, 0]
            # Nothing of the old episode leaks in: obs produced within this episode only.
            assert np.all(seg <= steps[a:b, e]) and np.all(np.diff(seg) >= 0)
            assert np.all(seg < L)
        # The first step of a new episode: uniform has min delay 1, so s0 is shown again.
        for a in starts[1:]:
            if a < T:
                assert obs[a, e, 0] == 0 and reward[a, e] == 0 and age[a, e] == 1 and steps[a, e] == 1


# ------------------------------------------------------------------ MJX hopper


@pytest.fixture(scope="module")
def hopper_run():
    """16 delayed MJX hoppers x 20 steps, and the undelayed physics driven alongside."""
    N, T = 16, 20
    env = make_env("hopper", obs_delay="uniform", action_delay="gamma", episode_length=1000, num_envs=N)
    inner = env.env.env  # EpisodeWrapper(hopper)

    @jax.jit
    def run(key):
        s = env.reset(key)
        acts = jax.random.uniform(jax.random.PRNGKey(5), (T, N, env.action_size), minval=-1, maxval=1)

        def body(carry, a):
            s, raw = carry
            s = env.step(s, a)
            # The same physics, stepped with the actions the delayed env applied.
            raw = jax.vmap(inner.step)(raw, s.info["applied_action"])
            out = dict(obs=s.obs, reward=s.reward, done=s.done, age=s.info["obs_age"],
                       applied=s.info["applied_action"], history=s.info["action_history"],
                       raw_obs=raw.obs, raw_reward=raw.reward, raw_done=raw.done)
            return (s, raw), out

        _, out = jax.lax.scan(body, (s, s.env.inner), acts)
        return s, acts, out

    s0, acts, out = to_np(run(jax.random.PRNGKey(0)))
    return env, s0, acts, out, N, T


def test_hopper_shapes_and_finite(hopper_run):
    env, s0, acts, out, N, T = hopper_run
    assert env.observation_size == 11 and env.action_size == 3  # hopper's: 5 positions, 6 velocities
    assert out["obs"].shape == (T, N, 11) and out["reward"].shape == (T, N)
    assert out["applied"].shape == (T, N, 3) and out["history"].shape == (T, N, 13 + 6, 3)
    for k in ("obs", "reward", "raw_obs", "applied"):
        assert np.all(np.isfinite(out[k])), k
    done = out["done"] > 0
    assert np.all(out["age"][done] == 0)  # auto-reset: the fresh obs, just produced
    assert np.all((out["age"][~done] >= 1) & (out["age"][~done] <= 13))


def test_hopper_delayed_obs_is_an_earlier_physics_obs(hopper_run):
    """Shown obs = the undelayed obs produced `age` steps ago; rewards add up."""
    env, s0, acts, out, N, T = hopper_run
    raw_obs = np.concatenate([s0.obs[None], out["raw_obs"]])  # index = production step
    raw_cum = np.concatenate([np.zeros((1, N)), np.cumsum(out["raw_reward"], axis=0)])
    live = np.cumsum(out["raw_done"], axis=0) == 0  # before any termination (and auto-reset)
    assert live.mean() > 0.5
    now = np.arange(1, T + 1)[:, None]
    produced = now - out["age"]
    e = np.arange(N)[None, :]
    np.testing.assert_allclose(out["obs"][live], raw_obs[produced, e][live], rtol=1e-5, atol=1e-5)
    shown_cum = raw_cum[produced, e]
    expected_reward = np.diff(np.concatenate([np.zeros((1, N)), shown_cum]), axis=0)
    np.testing.assert_allclose(out["reward"][live], expected_reward[live], rtol=1e-4, atol=1e-4)
    # Applied actions are sent ones, 1 to 6 steps old (gamma), zeros before any arrived.
    for t in range(T):
        for k in range(N):
            if not live[t, k]:
                continue
            a = out["applied"][t, k]
            if np.all(a == 0):
                assert t < 6
                continue
            ages = [t - s for s in range(t + 1) if np.array_equal(acts[s, k], a)]
            assert len(ages) == 1 and 1 <= ages[0] <= 6


def test_observation_size_traces_the_inner_reset_once_abstractly():
    """The size comes from an abstract trace of reset, not from running it (brax's own
    ``observation_size`` runs an MJX reset op by op: seconds per call), and is kept."""
    calls = []

    class Recording(CounterEnv):
        def reset(self, rng):
            calls.append(isinstance(rng, jax.core.Tracer))
            return super().reset(rng)

    env = DelayedEnv(EpisodeWrapper(Recording(3), 10, 1), obs_delay="uniform", action_delay="constant:2")
    assert env.observation_size == 1 + 3 and env.observation_size == 1 + 3
    assert calls == [True]  # one call, on a tracer: nothing ran
    s = env.reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (env.observation_size,)


@pytest.mark.parametrize("kwargs,match", [
    (dict(name="hoper"), "unknown env"),
    (dict(name="counter", num_envs=0), "num_envs"),
    (dict(name="counter", episode_length=0), "episode_length"),
    (dict(name="counter", obs_delay="gama"), "accepted delay specs"),
    (dict(name="counter", action_delay="constant:-2"), ">= 0"),
    (dict(name="hopper", backend="physx"), "unknown backend"),
])
def test_make_env_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_env(**kwargs)
