"""Encoder model: quantisation to the count grid and seeded Gaussian position noise."""

import math

import numpy as np
import pytest
from scipy.stats import norm

from ropod.params import ParameterError, PerAxis
from ropod.plant.sensors import DEFAULT_RESOLUTION, IDEAL, Encoders, count_noise, quantise

STD = (1e-4, 2e-4, 1e-3)  # m, m, rad: deliberately different per axis


# --------------------------------------------------------------------------
# quantise
# --------------------------------------------------------------------------

def test_quantise_rounds_to_nearest_grid_point():
    q = DEFAULT_RESOLUTION[0]
    values = np.random.default_rng(1).uniform(-2.0, 2.0, 20_000)
    counts = values / q
    # leave out values within 1e-6 count of a half count: there the float
    # rounding of v/q + 0.5 may legitimately decide either way
    clear = np.abs(counts - np.floor(counts) - 0.5) > 1e-6
    assert clear.mean() > 0.99
    for v in values[clear]:
        r = quantise(v, q)
        # independent reference: Python's round() to the nearest count, times q
        # (the same single float product the kernel forms: equal bit for bit)
        assert r == round(v / q) * q
        # and it is within half a count (+ 1e-12 count for the two roundings)
        assert abs(r - v) <= q * (0.5 + 1e-12)


@pytest.mark.parametrize("value, expected", [
    (0.3, 0.25), (0.4, 0.5), (-0.3, -0.25), (-0.4, -0.5), (1.0, 1.0), (0.0, 0.0),
    # exact half counts (exactly representable with q = 0.25) round up, towards
    # +inf, as floor(v / q + 1/2) does: no change of convention at zero
    (0.125, 0.25), (-0.125, 0.0), (0.375, 0.5), (-0.375, -0.25),
])
def test_quantise_examples(value, expected):
    # q = 0.25 and these values are exact binary fractions: exact results
    assert quantise(value, 0.25) == expected


def test_quantise_is_idempotent_on_grid_points():
    q = DEFAULT_RESOLUTION[2]
    for k in range(-5000, 5001, 37):
        g = quantise(k * q, q)
        assert quantise(g, q) == g


@pytest.mark.parametrize("value", [0.0, 1e-300, -3.7, 123.456789, 4.6e-5 / 3])
def test_quantise_resolution_zero_is_ideal(value):
    # resolution 0: the value passes unchanged, bit for bit
    assert quantise(value, 0.0) == value


# --------------------------------------------------------------------------
# Encoders
# --------------------------------------------------------------------------

def test_default_resolution_from_encoder_geometry():
    # 8192 counts per wheel turn on a 0.06 m wheel: 2 pi 0.06 / 8192 = 4.602e-5 m,
    # printed to two figures (half a unit of the last digit: 0.05e-5); yaw = 4.6e-5 / 0.2 m
    assert abs(DEFAULT_RESOLUTION[0] - 2 * math.pi * 0.06 / 8192) <= 0.05e-5
    assert DEFAULT_RESOLUTION[1] == DEFAULT_RESOLUTION[0]
    assert DEFAULT_RESOLUTION[2] == pytest.approx(DEFAULT_RESOLUTION[0] / 0.2, rel=1e-12)
    assert np.array_equal(Encoders().resolution_array(), DEFAULT_RESOLUTION)


def test_ideal_encoders():
    assert tuple(IDEAL.resolution) == (0.0, 0.0, 0.0)
    assert not IDEAL.noise(100).any()


def test_scalar_and_tuple_settings_normalise_per_axis():
    enc = Encoders(resolution=1e-4, noise_std=(1e-5, 0.0, 2e-5), seed=5)
    assert enc.resolution == PerAxis(1e-4, 1e-4, 1e-4)
    assert enc.noise_std == PerAxis(1e-5, 0.0, 2e-5)
    assert enc.resolution_array().dtype == float


def test_count_noise_in_si_units():
    # by hand: half a count of the default encoders is 0.5 x 4.6e-5 m = 2.3e-5 m on x and y and
    # 0.5 x 2.3e-4 rad = 1.15e-4 rad on yaw (one product per axis: within one rounding, 1e-15 relative)
    assert count_noise(0.5) == pytest.approx((2.3e-5, 2.3e-5, 1.15e-4), rel=1e-15)
    # two counts of a 1 mm / 1 mm / 0.01 rad grid: 2 mm, 2 mm, 0.02 rad
    assert count_noise(2, (1e-3, 1e-3, 1e-2)) == pytest.approx((2e-3, 2e-3, 2e-2), rel=1e-15)
    assert count_noise(0.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("counts, message", [
    (-0.5, r"noise_counts = -0\.5: must be >= 0"),
    (math.nan, r"noise_counts = nan: must be finite"),
    (True, r"noise_counts = True: must be a real number"),
    ("0.5", r"noise_counts = '0\.5': must be a real number"),
])
def test_count_noise_refuses_what_is_not_a_count(counts, message):
    with pytest.raises(ParameterError, match=message):
        count_noise(counts)


def test_noise_reproducible_with_same_seed():
    a = Encoders(noise_std=STD, seed=3)
    first = a.noise(1000)
    assert first.shape == (1000, 3)
    assert np.array_equal(first, a.noise(1000))  # same object, called again
    assert np.array_equal(first, Encoders(noise_std=STD, seed=3).noise(1000))  # a new one


def test_noise_differs_with_another_seed():
    a = Encoders(noise_std=STD, seed=3).noise(1000)
    b = Encoders(noise_std=STD, seed=4).noise(1000)
    # independent continuous samples: equal values have probability 0
    assert not np.any(a == b)


def test_zero_noise_is_exactly_zero():
    assert not Encoders(noise_std=0.0, seed=9).noise(500).any()
    # and a noiseless axis stays exactly zero next to noisy ones
    n = Encoders(noise_std=(1e-4, 0.0, 1e-3), seed=9).noise(500)
    assert not n[:, 1].any() and n[:, 0].all() and n[:, 2].all()


def test_noise_statistics_match_configured_std():
    n_samples = 200_000
    samples = Encoders(noise_std=STD, seed=11).noise(n_samples)
    std = np.array(STD)
    # sample std of N Gaussian samples: relative standard error 1/sqrt(2(N-1)) = 1.6e-3;
    # 5 standard errors (two-sided p ~ 6e-7 per axis) = 7.9e-3 relative
    rel_se = 1.0 / math.sqrt(2 * (n_samples - 1))
    assert np.all(np.abs(samples.std(axis=0, ddof=1) / std - 1.0) < 5 * rel_se)
    # zero mean: standard error std / sqrt(N), 5 of them
    assert np.all(np.abs(samples.mean(axis=0)) < 5 * std / math.sqrt(n_samples))
    # axes independent: sample correlation has standard error 1/sqrt(N)
    corr = np.corrcoef(samples.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 5 / math.sqrt(n_samples))


def test_noise_below_a_count_flickers_with_gaussian_probability():
    # the model quantise(x + n, q): a body resting 0.3 counts above a grid line
    # under noise of std 0.3 counts reads round(0.3 + n/q): 1 count for
    # 0.2 <= n/q < 1.2 (p = Phi(4) - Phi(2/3) = 0.2525), -1 for n/q < -0.8
    # (p = Phi(-8/3) = 0.38 %), otherwise 0 (2 counts needs n > 4 std: 3e-5)
    q = 1e-4
    n_samples = 100_000
    noise = Encoders(resolution=q, noise_std=0.3 * q, seed=21).noise(n_samples)[:, 0]
    counts = np.array([quantise(0.3 * q + n, q) for n in noise]) / q
    counts = np.round(counts).astype(int)
    p_up = norm.sf(0.2 / 0.3)
    p_down = norm.cdf(-0.8 / 0.3)
    assert set(np.unique(counts)) <= {-1, 0, 1, 2}
    for value, p in ((1, p_up - norm.sf(1.2 / 0.3)), (-1, p_down)):
        # binomial: standard error sqrt(p (1 - p) / N), 5 of them
        assert abs(np.mean(counts == value) - p) < 5 * math.sqrt(p * (1 - p) / n_samples)


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(resolution=-1e-3), r"resolution\.x = -0\.001: must be >= 0"),
    (dict(resolution=(1e-5, -1e-5, 0.0)), r"resolution\.y = -1e-05: must be >= 0"),
    (dict(resolution=math.nan), r"resolution\.x = nan: must be finite"),
    (dict(resolution=(1e-5, 1e-5)), r"resolution = .*: must be one value or three"),
    (dict(noise_std=math.nan), r"noise_std\.x = nan: must be finite"),
    (dict(noise_std=(0.0, 0.0, math.inf)), r"noise_std\.phi = inf: must be finite"),
    (dict(noise_std=-1e-6), r"noise_std\.x = -1e-06: must be >= 0"),
    (dict(seed=-1), r"seed = -1: must be an integer >= 0"),
    (dict(seed=1.5), r"seed = 1\.5: must be an integer >= 0"),
])
def test_encoder_validation(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        Encoders(**kwargs)
