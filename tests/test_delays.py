"""Tests of d2ac_jax.delays: named pmfs, statistics, sampling, parsing, errors.

Expectations come from the authors' table (shared/paper/official-implementation.md,
copied below), hand computation or independent NumPy code, never from the
module's own outputs.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

from d2ac_jax import delays

# The official table, support starting at delay 1 (P(delay = 0) = 0 for all).
OFFICIAL = {
    "gamma": [0.34060516, 0.3900214, 0.18700785, 0.06177684, 0.01664414, 0.00394461],
    "uniform": [0.07693] * 4 + [0.07692] * 9,
    "double_gaussian": [0.03982, 0.12356, 0.15381, 0.13144, 0.10588, 0.13168, 0.15682, 0.11015,
                        0.04098, 0.00586],
}
# Means of the age of the observation the agent sees, from the same document.
DOC_SEEN_AGE_MEAN = {"gamma": 1.85, "uniform": 4.21}
DOC_SAMPLED_MEAN = {"gamma": 2.04, "uniform": 7.0}

HYP = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_pmf(draw, max_len=12, allow_zeros=True):
    """A hypothesis-drawn pmf with a positive last entry (some inner zeros)."""
    n = draw(st.integers(1, max_len))
    w = draw(st.lists(st.floats(0.0, 1.0) if allow_zeros else st.floats(0.05, 1.0),
                      min_size=n, max_size=n))
    w = np.asarray(w, dtype=np.float64)
    w[-1] = max(w[-1], 0.05)
    # Zero some entries outright so zero-mass gaps are exercised.
    if allow_zeros and n > 1:
        mask = draw(st.lists(st.booleans(), min_size=n - 1, max_size=n - 1))
        w[:-1][np.asarray(mask)] = 0.0
    return w / w.sum()


pmfs = st.composite(random_pmf)


# ---------------------------------------------------------------- named pmfs


@pytest.mark.parametrize("name", sorted(OFFICIAL))
def test_named_pmf_matches_official_table(name):
    d = delays.get(name)
    expected = np.concatenate([[0.0], OFFICIAL[name]])
    assert d.pmf.shape == expected.shape
    # Renormalisation moves no entry by more than 1e-5 (module docstring).
    np.testing.assert_allclose(d.pmf, expected / expected.sum(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.pmf, expected, rtol=0, atol=1e-5)
    assert d.pmf[0] == 0.0
    assert math.isclose(d.pmf.sum(), 1.0, abs_tol=1e-12)
    assert d.name == name


def test_named_supports_and_stats():
    # Hand-computed from the table.
    g = delays.get("gamma")
    assert (g.min_delay, g.max_delay) == (1, 6)
    table = np.asarray(OFFICIAL["gamma"])
    assert g.mean == pytest.approx(float(np.dot(np.arange(1, 7), table / table.sum())), abs=1e-12)
    assert g.mean == pytest.approx(DOC_SAMPLED_MEAN["gamma"], abs=0.005)

    u = delays.get("uniform")
    assert (u.min_delay, u.max_delay) == (1, 13)
    assert u.mean == pytest.approx(7.0, abs=1e-3)  # (1 + 13) / 2

    dg = delays.get("double_gaussian")
    assert (dg.min_delay, dg.max_delay) == (1, 10)

    none = delays.get("none")
    assert (none.min_delay, none.max_delay, none.mean) == (0, 0, 0.0)
    np.testing.assert_array_equal(none.pmf, [1.0])
    assert delays.get("0") == none


def test_spec_is_case_and_space_insensitive_and_passes_distributions_through():
    assert delays.get("  Gamma ") == delays.get("gamma")
    d = delays.get("uniform")
    assert delays.get(d) is d


def test_cdf_and_padded():
    d = delays.from_pmf([0.0, 0.25, 0.0, 0.75])
    np.testing.assert_allclose(d.cdf, [0.0, 0.25, 0.25, 1.0])
    np.testing.assert_allclose(d.padded(6), [0.0, 0.25, 0.0, 0.75, 0.0, 0.0])
    assert (d.min_delay, d.max_delay) == (1, 3)
    assert d.mean == pytest.approx(0.25 * 1 + 0.75 * 3)
    with pytest.raises(ValueError, match="pad"):
        d.padded(3)


def test_trailing_zeros_trimmed_and_pmf_read_only():
    d = delays.from_pmf([0.5, 0.5, 0.0, 0.0])
    assert d.max_delay == 1
    np.testing.assert_array_equal(d.pmf, [0.5, 0.5])
    with pytest.raises(ValueError):
        d.pmf[0] = 1.0  # read-only array
    # Equality / hashing by value.
    assert d == delays.from_pmf([0.5, 0.5])
    assert hash(d) == hash(delays.from_pmf(np.array([0.5, 0.5])))
    assert d != delays.from_pmf([0.25, 0.75])


def test_from_pmf_accepts_generators_and_renormalises_within_tolerance():
    d = delays.from_pmf(x for x in (0.0, 0.50003, 0.5))
    assert d.pmf.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(d.pmf, np.array([0.0, 0.50003, 0.5]) / 1.00003)


# ----------------------------------------------------- age of what is seen


def survival_reference(pmf):
    """P(age > a) = prod_{s<=a} (1 - F(s)), F by an explicit loop."""
    out, acc, f = [], 1.0, 0.0
    for s in range(len(pmf)):
        f += pmf[s]
        acc *= max(0.0, 1.0 - f)
        out.append(acc)
    return np.asarray(out)


@pytest.mark.parametrize("name", sorted(DOC_SEEN_AGE_MEAN))
def test_seen_age_mean_matches_documented(name):
    d = delays.get(name)
    assert d.seen_age_mean() == pytest.approx(DOC_SEEN_AGE_MEAN[name], abs=0.005)
    assert d.seen_age_mean() == pytest.approx(survival_reference(d.pmf).sum(), abs=1e-12)
    # Keeping the newest arrival makes what is seen younger than a fresh draw.
    assert d.seen_age_mean() < d.mean


def test_seen_age_mean_by_monte_carlo():
    """Independent check: simulate the newest-arrival rule in NumPy."""
    d = delays.get("uniform")
    rng = np.random.default_rng(0)
    T, burn = 60_000, 20
    dl = rng.choice(len(d.pmf), size=T, p=d.pmf)
    arrival = np.arange(T) + dl
    ages = []
    for now in range(burn, T - 20):
        ms = np.arange(now - d.max_delay, now + 1)
        arrived = ms[arrival[ms] <= now]
        ages.append(now - arrived.max())
    assert np.mean(ages) == pytest.approx(d.seen_age_mean(), abs=0.05)


def test_seen_age_of_constant_and_none():
    assert delays.constant(4).seen_age_mean() == pytest.approx(4.0)
    assert delays.get("none").seen_age_mean() == pytest.approx(0.0)


# ----------------------------------------------------------------- sampling


@pytest.fixture(scope="module")
def jitted_sampler():
    @jax.jit
    def draw(key, pmf):
        return delays.sample_delays(key, pmf, (200_000,))

    return draw


@pytest.mark.parametrize("name", ["gamma", "uniform", "double_gaussian", "constant:3"])
def test_sample_in_jit_matches_pmf(name):
    d = delays.get(name)
    draw = jax.jit(lambda k: d.sample(k, (200_000,)))
    x = np.asarray(draw(jax.random.PRNGKey(1)))
    assert x.dtype == np.int32 and x.shape == (200_000,)
    assert x.min() >= 0 and x.max() <= d.max_delay
    # Zero-mass delays are never drawn.
    assert np.all(d.pmf[x] > 0)
    counts = np.bincount(x, minlength=len(d.pmf))
    support = d.pmf > 0
    expected = d.pmf[support] * x.size
    if support.sum() > 1:
        chi2 = np.sum((counts[support] - expected) ** 2 / expected)
        df = int(support.sum()) - 1
        assert chi2 < stats.chi2.ppf(1 - 1e-6, df), (chi2, df)
    else:
        assert counts[support][0] == x.size


def test_sample_shape_and_vmap():
    d = delays.get("gamma")
    keys = jax.random.split(jax.random.PRNGKey(0), 5)
    x = jax.jit(jax.vmap(lambda k: d.sample(k, (3, 4))))(keys)
    assert x.shape == (5, 3, 4) and x.dtype == jnp.int32
    assert d.sample(jax.random.PRNGKey(0)).shape == ()


@HYP
@given(p=pmfs(max_len=8))
def test_sample_never_draws_zero_mass_random_pmfs(jitted_sampler, p):
    padded = np.pad(p, (0, 8 - len(p)))  # fixed length: one compilation
    x = np.asarray(jitted_sampler(jax.random.PRNGKey(len(p)), jnp.asarray(padded, jnp.float32)))
    assert np.all(padded[x] > 0)
    freq = np.bincount(x, minlength=8) / x.size
    # 200k draws: a 5-sigma band is below 0.006 for any p.
    np.testing.assert_allclose(freq, padded, atol=0.006)


# ------------------------------------------------------- constant and files


@pytest.mark.parametrize("k", [0, 1, 5, 17])
def test_constant(k):
    for d in (delays.constant(k), delays.get(f"constant:{k}"), delays.get(f"CONSTANT: {k}")):
        assert (d.min_delay, d.max_delay, d.mean) == (k, k, float(k))
        expected = np.zeros(k + 1)
        expected[k] = 1.0
        np.testing.assert_array_equal(d.pmf, expected)
    assert delays.constant(np.int64(k)) == delays.constant(k)


def test_file_spec_with_comments_and_blank_lines(tmp_path):
    f = tmp_path / "measured.txt"
    f.write_text("# measured round trips, in steps\n\n2\n 3 \n2\n# another comment\n\n5\n2.0\n")
    d = delays.get(f"file:{f}")
    # Samples 2, 3, 2, 5, 2 -> counts {2: 3, 3: 1, 5: 1} of 5; tail mass of 5 is 0.2 > 1e-3.
    np.testing.assert_allclose(d.pmf, [0, 0, 0.6, 0.2, 0, 0.2])
    assert d.mean == pytest.approx((2 * 3 + 3 + 5) / 5)
    assert "measured.txt" in d.name


def test_from_samples_threshold_trimming_by_hand():
    # 997 x 1, 2 x 4, 1 x 9 (1000 samples): P(>1) = 0.003, P(>4) = 0.001, P(>9) = 0.
    s = [1] * 997 + [4] * 2 + [9]
    d = delays.from_samples(s)  # default threshold 1e-3: cut after 4
    np.testing.assert_allclose(d.pmf, np.array([0, 997, 0, 0, 2]) / 999)
    d = delays.from_samples(s, threshold=0.003)  # cut after 1
    np.testing.assert_allclose(d.pmf, [0.0, 1.0])
    d = delays.from_samples(s, threshold=0.0)  # keep everything
    expected = np.zeros(10)
    expected[[1, 4, 9]] = [0.997, 0.002, 0.001]
    np.testing.assert_allclose(d.pmf, expected)
    d = delays.from_samples(s, threshold=0.0009)  # just under P(>4): keep all
    assert d.max_delay == 9
    # Samples given as a 2-D array are flattened.
    np.testing.assert_allclose(delays.from_samples(np.array([[0, 1], [1, 1]]), 0.0).pmf, [0.25, 0.75])


@HYP
@given(samples=st.lists(st.integers(0, 15), min_size=1, max_size=200),
       threshold=st.sampled_from([0.0, 1e-3, 0.01, 0.05, 0.2]))
def test_from_samples_property(samples, threshold):
    d = delays.from_samples(samples, threshold=threshold)
    s = np.asarray(samples)
    D = d.max_delay
    # The dropped tail is at most threshold, and D is the smallest such cut.
    assert np.mean(s > D) <= threshold + 1e-12
    if D > 0:
        assert np.mean(s > D - 1) > threshold
    kept = s[s <= D]
    np.testing.assert_allclose(d.pmf, np.bincount(kept, minlength=D + 1) / kept.size, atol=1e-12)


# -------------------------------------------------------------------- joint


def brute_force_convolution(p, q):
    out = np.zeros(len(p) + len(q) - 1)
    for i in range(len(p)):
        for j in range(len(q)):
            out[i + j] += p[i] * q[j]
    return out


@pytest.mark.parametrize("a,b", [("gamma", "uniform"), ("gamma", "gamma"), ("none", "double_gaussian"),
                                 ("constant:2", "gamma"), ("constant:0", "constant:0")])
def test_joint_named(a, b):
    da, db = delays.get(a), delays.get(b)
    j = delays.joint(da, db)
    np.testing.assert_allclose(j.pmf, brute_force_convolution(da.pmf, db.pmf), atol=1e-12)
    assert j.mean == pytest.approx(da.mean + db.mean, abs=1e-9)
    assert j.min_delay == da.min_delay + db.min_delay
    assert j.max_delay == da.max_delay + db.max_delay


def test_joint_constant_shifts():
    g = delays.get("gamma")
    j = delays.joint(delays.constant(3), g)
    np.testing.assert_allclose(j.pmf, np.concatenate([np.zeros(3), g.pmf]), atol=1e-15)


@HYP
@given(p=pmfs(), q=pmfs())
def test_joint_random_pmfs(p, q):
    """Proposition 1: the joint delay is the convolution; means add."""
    da, db = delays.from_pmf(p), delays.from_pmf(q)
    j = delays.joint(da, db)
    np.testing.assert_allclose(j.pmf, brute_force_convolution(da.pmf, db.pmf), atol=1e-12)
    assert j.mean == pytest.approx(da.mean + db.mean, abs=1e-9)
    assert j.pmf.sum() == pytest.approx(1.0, abs=1e-12)


@HYP
@given(p=pmfs())
def test_random_pmf_stats(p):
    d = delays.from_pmf(p)
    nz = np.flatnonzero(p)
    assert d.min_delay == nz[0] and d.max_delay == nz[-1]
    assert d.mean == pytest.approx(sum(i * v for i, v in enumerate(p)), abs=1e-9)
    assert d.seen_age_mean() == pytest.approx(survival_reference(d.pmf).sum(), abs=1e-9)
    assert 0.0 <= d.seen_age_mean() <= d.mean + 1e-9


# ------------------------------------------------------------------- errors


@pytest.mark.parametrize("pmf,match", [
    ([0.5, -0.1, 0.6], "non-negative"),
    ([0.5, float("nan"), 0.5], "NaN"),
    ([0.5, float("inf")], "finite"),
    ([], "at least one"),
    ([0.5, 0.4], "sum to 1"),
    ([0.6, 0.6], "sum to 1"),
    ([0.0, 0.0], "sum to 1"),
    ([[0.5, 0.5]], "1-D"),
    (None, "sequence"),
    (3, "sequence"),
    (["a", "b"], "numbers"),
])
def test_bad_pmf_raises(pmf, match):
    with pytest.raises(ValueError, match=match):
        delays.from_pmf(pmf)


@pytest.mark.parametrize("samples,match", [
    ([1, -2, 3], ">= 0"),
    ([1, 2.5], "whole numbers"),
    ([1, float("nan")], "NaN"),
    ([], "no delay samples"),
    (["x"], "numbers"),
])
def test_bad_samples_raise(samples, match):
    with pytest.raises(ValueError, match=match):
        delays.from_samples(samples)


@pytest.mark.parametrize("threshold", [-0.1, 1.0, float("nan")])
def test_bad_threshold_raises(threshold):
    with pytest.raises(ValueError, match="threshold"):
        delays.from_samples([1, 2], threshold=threshold)


@pytest.mark.parametrize("spec", ["gama", "poisson", "", "   ", None, 3, "constant", "uniform:3"])
def test_unknown_spec_raises_with_help(spec):
    with pytest.raises(ValueError, match="accepted delay specs"):
        delays.get(spec)


@pytest.mark.parametrize("spec,match", [
    ("constant:abc", "non-negative integer"),
    ("constant:", "non-negative integer"),
    ("constant:2.5", "non-negative integer"),
    ("constant:-1", ">= 0"),
])
def test_bad_constant_spec_raises(spec, match):
    with pytest.raises(ValueError, match=match):
        delays.get(spec)


@pytest.mark.parametrize("k", [-1, 2.5, True, "3", None])
def test_bad_constant_arg_raises(k):
    with pytest.raises(ValueError, match="non-negative integer"):
        delays.constant(k)


def test_missing_file_raises(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        delays.get(f"file:{tmp_path / 'nope.txt'}")
    with pytest.raises(ValueError, match="is a directory"):
        delays.get(f"file:{tmp_path}")


@pytest.mark.parametrize("content,match", [
    ("1\n2\nabc\n", r"bad\.txt:3: not a number: 'abc'"),
    ("# c\n1\n1 2\n", r"bad\.txt:3: not a number"),
    ("1\n-3\n", r"bad\.txt: delay samples must be >= 0"),
    ("1\n2.5\n", r"bad\.txt: delay samples must be whole numbers"),
    ("# only comments\n\n", r"bad\.txt: no delay samples"),
    ("1\nnan\n", r"bad\.txt: delay samples contain NaN"),
])
def test_bad_file_raises(tmp_path, content, match):
    f = tmp_path / "bad.txt"
    f.write_text(content)
    with pytest.raises(ValueError, match=match):
        delays.get(f"file:{f}")
