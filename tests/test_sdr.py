"""The SDR target against an independent NumPy loop, and its properties."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from d2ac_jax import sdr


def reference_target(rewards, terminals, episode_ends, next_values, pmf, gamma):
    """One window, float64, written as a walk along the window.

    Step k counts only while no earlier step of the window ended the episode;
    its target is ``r_k + gamma^max(k, 1) (1 - terminal_k) v_k``. The mixture
    renormalises the pmf over the counted steps; with no mass left the target
    is step 0's.
    """
    num, den = 0.0, 0.0
    y = []
    for k in range(len(rewards)):
        bootstrap = 0.0 if terminals[k] else gamma ** max(k, 1) * next_values[k]
        y.append(rewards[k] + bootstrap)
        num += pmf[k] * y[k]
        den += pmf[k]
        if episode_ends[k]:
            break  # steps past an episode end belong to another episode
    return y[0] if den == 0 else num / den


def random_windows(rng, n, window):
    """``n`` windows of length ``window``: rewards, flags (terminal => episode end), values, pmfs."""
    rewards = rng.normal(size=(n, window)) * 3
    values = rng.normal(size=(n, window)) * 10
    terminal = rng.random((n, window)) < 0.15
    truncated = rng.random((n, window)) < 0.15
    ends = terminal | truncated
    pmf = rng.dirichlet(np.ones(window), size=n)
    pmf *= rng.random((n, window)) < 0.6  # zeros, sometimes everywhere before the first end
    pmf[pmf.sum(1) == 0, -1] = 1.0
    pmf /= pmf.sum(1, keepdims=True)
    return rewards, terminal, ends, values, pmf


batched_target = jax.jit(jax.vmap(sdr.sdr_target, in_axes=(0, 0, 0, 0, 0, None)))
batched_weights = jax.jit(jax.vmap(sdr.sdr_weights))


@pytest.mark.parametrize("window", [1, 2, 3, 5, 7, 14])
def test_sdr_target_matches_numpy_loop_under_vmap(window):
    rng = np.random.default_rng(window)
    n = 400
    r, term, ends, v, pmf = random_windows(rng, n, window)
    for gamma in (0.99, 0.7):
        got = np.asarray(batched_target(
            jnp.asarray(r, jnp.float32), jnp.asarray(term, jnp.float32), jnp.asarray(ends, jnp.float32),
            jnp.asarray(v, jnp.float32), jnp.asarray(pmf, jnp.float32), gamma))
        want = np.array([reference_target(r[i], term[i], ends[i], v[i], pmf[i], gamma) for i in range(n)])
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-4)
    # The draw really covers the interesting cases (so the comparison above means something).
    if window > 2:
        first_end_has_no_mass = [ends[i].any() and pmf[i, : np.argmax(ends[i]) + 1].sum() == 0 for i in range(n)]
        assert any(first_end_has_no_mass)
        assert (term & ~ends).sum() == 0 and (ends & ~term).any() and term.any()


def test_sdr_target_matches_official_formula_without_episode_ends():
    """No episode end in the window: the target is the official ``sum_k p_k y_k`` exactly as coded."""
    rng = np.random.default_rng(1)
    n, window, gamma = 200, 7, 0.99
    r, _, _, v, pmf = random_windows(rng, n, window)
    zeros = np.zeros((n, window), np.float32)
    got = np.asarray(batched_target(jnp.asarray(r, jnp.float32), zeros, zeros, jnp.asarray(v, jnp.float32),
                                    jnp.asarray(pmf, jnp.float32), gamma))
    k = np.arange(window)
    want = np.sum(pmf * (r + gamma ** np.maximum(k, 1) * v), axis=1)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-4)


def ftz(x):
    """XLA on CPU flushes float32 subnormals to zero."""
    return np.float32(0) if abs(x) < np.finfo(np.float32).tiny else x


finite32 = dict(width=32, allow_subnormal=False)


@given(r=st.floats(-100, 100, **finite32), v=st.floats(-100, 100, **finite32), term=st.booleans(),
       trunc=st.booleans(), gamma=st.floats(0.0, 1.0, exclude_max=True, **finite32))
@settings(max_examples=60, deadline=None)
def test_no_delay_reduces_to_one_step_soft_target(r, v, term, trunc, gamma):
    end = term or trunc
    f32 = np.float32
    got = sdr.sdr_target(jnp.array([r], jnp.float32), jnp.array([term], jnp.float32), jnp.array([end], jnp.float32),
                         jnp.array([v], jnp.float32), jnp.array([1.0], jnp.float32), gamma)
    # r + gamma (1 - terminal) v in float32, bit for bit (a truncation bootstraps: its flag is not used)
    want = ftz(f32(r) + ftz(ftz(f32(gamma) * (f32(1) - f32(term))) * f32(v)))
    assert float(got) == float(want)
    if term:
        assert float(got) == f32(r)  # termination: no bootstrap at all


@st.composite
def windows(draw):
    window = draw(st.integers(1, 10))
    pmf = np.array(draw(st.lists(st.sampled_from([0.0, 0.05, 0.3, 1.0, 2.0]), min_size=window, max_size=window)))
    if pmf.sum() == 0:
        pmf[draw(st.integers(0, window - 1))] = 1.0
    ends = np.array(draw(st.lists(st.booleans(), min_size=window, max_size=window)))
    return pmf / pmf.sum(), ends


@given(windows())
@settings(max_examples=150, deadline=None)
def test_weight_properties(case):
    pmf, ends = case
    w = np.asarray(sdr.sdr_weights(jnp.asarray(ends, jnp.float32), jnp.asarray(pmf, jnp.float32)))
    assert np.all(w >= 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-6)
    last = np.argmax(ends) if ends.any() else len(ends) - 1  # the first episode end is still counted
    assert np.all(w[last + 1:] == 0)
    kept = pmf[: last + 1]
    if kept.sum() == 0:
        np.testing.assert_array_equal(w, np.eye(len(pmf))[0])  # nothing valid: all on step 0
    else:
        np.testing.assert_allclose(w[: last + 1], kept / kept.sum(), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("delay", [0, 1, 2, 5])
def test_constant_delay_picks_step_k(delay):
    window = delay + 1
    rng = np.random.default_rng(delay)
    pmf = np.zeros(window, np.float32)
    pmf[delay] = 1
    gamma = 0.9
    for _ in range(20):
        r, v = rng.normal(size=window).astype(np.float32), rng.normal(size=window).astype(np.float32)
        term = (rng.random(window) < 0.3).astype(np.float32)
        ends = np.zeros(window, np.float32)
        ends[delay] = term[delay]  # an end only at step K itself keeps step K valid
        got = float(sdr.sdr_target(r, term, ends, v, pmf, gamma))
        want = r[delay] + gamma ** max(delay, 1) * (1 - term[delay]) * v[delay]
        assert got == pytest.approx(want, rel=1e-5, abs=1e-5)
        if delay > 0:
            # an episode end before step K: step K is of another episode, fall back to step 0
            ends[rng.integers(0, delay)] = 1
            got = float(sdr.sdr_target(r, term, ends, v, pmf, gamma))
            assert got == pytest.approx(r[0] + gamma * (1 - term[0]) * v[0], rel=1e-5, abs=1e-5)


def test_weights_batched_shape_and_step_targets_discount():
    ends = jnp.zeros((3, 4))
    pmf = jnp.full((3, 4), 0.25)
    assert batched_weights(ends, pmf).shape == (3, 4)
    y = sdr.step_targets(jnp.zeros(4), jnp.zeros(4), jnp.ones(4), 0.5)
    np.testing.assert_allclose(np.asarray(y), [0.5, 0.5, 0.25, 0.125])
