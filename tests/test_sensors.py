"""Sensor models (bench.noise): the default path is today's white noise bit for bit; Gauss-Markov
noise has its variance and autocorrelation; bias, quantisation and skew are exact; the anti-alias
filter is the analogue Butterworth it says."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from bench.identify import czt_eem_oem
from bench.inputs import make_input
from bench.noise import (
    Sensor,
    add_noise,
    anti_alias,
    gauss_markov,
    measure,
    measure_record,
    quantise,
    run_rng,
    sensor_from_table,
    sensor_problems,
    skew,
)
from bench.plants.tf import TfPlant
from bench.record import Record

DT = 1 / 32
T = np.arange(960) * DT
CLEAN_Y = np.sin(T) * np.exp(-0.05 * T)
CLEAN_U = np.where((T > 1) & (T < 2.5), 1.0, 0.0)


@pytest.mark.parametrize("level,input_level", [(0.0, 0.0), (0.1, 0.0), (0.3, 0.2), (0.05, 0.5)])
def test_default_sensors_reproduce_add_noise_bit_for_bit(level, input_level):
    reference = run_rng(2016, "case", 7)
    u_ref, y_ref = add_noise(reference, CLEAN_U, CLEAN_Y, level, input_level)
    rng = run_rng(2016, "case", 7)
    u, y = measure_record(rng, CLEAN_U, CLEAN_Y, DT, Sensor(level=level), Sensor(level=input_level))
    np.testing.assert_array_equal(u, u_ref)
    np.testing.assert_array_equal(y, y_ref)
    # the same draws in the same order: both generators are left in the same state
    assert rng.standard_normal() == reference.standard_normal()
    rng = run_rng(2016, "case", 7)
    u, y = measure_record(rng, CLEAN_U, CLEAN_Y, DT, Sensor(level=level),
                          None if input_level == 0 else Sensor(level=input_level))
    np.testing.assert_array_equal(y, y_ref)
    np.testing.assert_array_equal(u, u_ref)


def test_gauss_markov_of_vanishing_correlation_time_is_the_white_draws():
    # common random numbers: every kind uses the same n standard normal draws
    white = measure(np.random.default_rng(3), CLEAN_Y, DT, Sensor(level=0.2))
    gm = measure(np.random.default_rng(3), CLEAN_Y, DT,
                 Sensor(kind="gauss-markov", correlation_s=1e-6 * DT, level=0.2))
    np.testing.assert_array_equal(gm, white)


def _gm_batch(m=4000, n=500, dt=0.01, tau=0.5):
    rng = np.random.default_rng(11)
    return np.array([gauss_markov(rng, n, dt, tau) for _ in range(m)])


def _ar1_standard_error(phi, samples):
    """Standard error of a mean of ``x_i x_{i+k}`` over AR(1) samples of unit variance: the
    sum of the correlations of ``x_i^2`` is ``(1 + phi^2) / (1 - phi^2)`` per sample, times 2."""
    return math.sqrt(2.0 * (1 + phi**2) / (1 - phi**2) / samples)


def test_gauss_markov_variance_is_one_from_the_first_sample_on():
    dt, tau = 0.01, 0.5
    x = _gm_batch(dt=dt, tau=tau)
    phi = math.exp(-dt / tau)
    # steady state at once: the first sample has unit variance across 4000 independent runs
    # (std of a sample variance of 4000 normals: sqrt(2/4000)); 4 standard errors
    assert np.var(x[:, 0]) == pytest.approx(1.0, abs=4 * math.sqrt(2 / x.shape[0]))
    se = _ar1_standard_error(phi, x.size)
    assert np.mean(x**2) == pytest.approx(1.0, abs=4 * se)


@pytest.mark.parametrize("lag", [1, 10, 25, 50, 100])
def test_gauss_markov_autocorrelation_is_exp_of_lag_over_tau(lag):
    dt, tau = 0.01, 0.5
    x = _gm_batch(dt=dt, tau=tau)
    phi = math.exp(-dt / tau)
    estimate = np.mean(x[:, :-lag] * x[:, lag:])
    se = _ar1_standard_error(phi, x[:, lag:].size)  # Var(x_i x_i+k) <= 2 for unit variance
    assert estimate == pytest.approx(math.exp(-lag * dt / tau), abs=4 * se)


def test_gauss_markov_sensor_std_is_level_times_rms_plus_std_in_quadrature():
    clean = np.sin(np.arange(200_000) * 0.01)
    sensor = Sensor(kind="gauss-markov", correlation_s=0.2, level=0.1, std=0.05)
    noise = measure(np.random.default_rng(5), clean, 0.01, sensor) - clean
    expected = math.hypot(0.1 * math.sqrt(np.mean(clean**2)), 0.05)
    phi = math.exp(-0.01 / 0.2)
    # relative standard error of a sample variance of AR(1) noise, halved for the std; 4 of them
    rel = 0.5 * _ar1_standard_error(phi, len(clean))
    assert np.std(noise) == pytest.approx(expected, rel=4 * rel)


def test_bias_is_added_exactly():
    y = measure(np.random.default_rng(0), CLEAN_Y, DT, Sensor(bias=0.125))
    np.testing.assert_array_equal(y, CLEAN_Y + 0.125)


def test_quantisation_rounds_to_the_nearest_step_halves_to_even():
    x = np.array([0.26, 0.24, -0.125, 0.375, -0.37, 1.0])
    np.testing.assert_array_equal(quantise(x, 0.25), [0.25, 0.25, 0.0, 0.5, -0.25, 1.0])
    q = quantise(CLEAN_Y, 0.01)
    np.testing.assert_allclose(q / 0.01, np.round(q / 0.01), rtol=0, atol=1e-9)
    assert np.max(np.abs(q - CLEAN_Y)) <= 0.005 + 1e-15
    y = measure(np.random.default_rng(0), CLEAN_Y, DT, Sensor(quantum=0.01, bias=0.003))
    np.testing.assert_array_equal(y, quantise(CLEAN_Y + 0.003, 0.01))


def test_skew_of_whole_samples_is_an_exact_shift():
    x = np.arange(10.0) ** 2
    np.testing.assert_array_equal(skew(x, 0.1, 0.3), [0, 0, 0, 0, 1, 4, 9, 16, 25, 36])
    np.testing.assert_array_equal(skew(x, 0.1, -0.2), [4, 9, 16, 25, 36, 49, 64, 81, 81, 81])
    np.testing.assert_array_equal(skew(x, 0.1, 0.0), x)


def test_fractional_skew_is_exact_for_a_signal_linear_between_samples():
    ramp = 2.0 + 0.5 * T
    late = skew(ramp, DT, 2.4 * DT)
    np.testing.assert_allclose(late[3:], 2.0 + 0.5 * (T[3:] - 2.4 * DT), rtol=0, atol=1e-12)
    assert late[0] == ramp[0]
    y = measure(np.random.default_rng(0), ramp, DT, Sensor(skew_s=2.4 * DT))
    np.testing.assert_array_equal(y, late)


@pytest.mark.parametrize("hold,interp", [("none", True), ("zoh", False)])
@pytest.mark.parametrize("order", [2, 4])
def test_anti_alias_is_the_analogue_butterworth_on_the_signal_the_samples_stand_for(hold, interp,
                                                                                      order):
    # scipy's lsim integrates the analogue filter for an input linear (interp=True) or held
    # (interp=False) between samples: an independent realisation of the same filter
    cutoff_hz = 4.0
    b, a = scipy.signal.butter(order, 2 * math.pi * cutoff_hz, analog=True)
    x = np.sin(3.0 * T) + CLEAN_U
    _, expected, _ = scipy.signal.lsim((b, a), x, T, interp=interp)
    got = anti_alias(x, DT, cutoff_hz, order, hold)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.max(np.abs(x)))


def test_anti_alias_starts_in_steady_state():
    np.testing.assert_allclose(anti_alias(np.full(50, 3.0), DT, 5.0, 4), 3.0, rtol=1e-12)


def _loes_record(output_sensor, input_sensor, hold="zoh"):
    plant = TfPlant(num=np.array([0.0509, 0.0261]), den=np.array([1.0, 1.2447, 1.0346]),
                    delay_s=0.0474)
    t = np.arange(1600) * DT
    u = make_input("sweep", t, amplitude=1.0, freq_start_rad_s=0.2, freq_end_rad_s=12.0,
                   sweep_s=40.0, start_s=1.0)
    u_m, y_m = measure_record(np.random.default_rng(0), u, plant.simulate(t, u).outputs, DT,
                              output_sensor, input_sensor, hold="zoh")
    return czt_eem_oem.identify(Record(t, u_m, y_m, hold)).theta


def test_skew_and_anti_alias_move_tau_as_documented():
    base = _loes_record(Sensor(), Sensor())[4]
    # a whole sample exactly (to the fit's convergence); 2.5 samples within the interpolation's
    # 1 ms
    assert _loes_record(Sensor(), Sensor(skew_s=DT))[4] - base == pytest.approx(-DT, abs=1e-6)
    assert _loes_record(Sensor(skew_s=2.5 * DT), Sensor())[4] - base == pytest.approx(
        2.5 * DT, abs=1e-3)
    order, cutoff_hz = 4, 5.0
    lag_s = 1 / (2 * math.pi * cutoff_hz * math.sin(math.pi / (2 * order)))
    aa = Sensor(anti_alias_hz=cutoff_hz, anti_alias_order=order)
    # low-frequency delay of the filter: the band's phase is not all at low frequency, 1 ms
    assert _loes_record(aa, Sensor())[4] - base == pytest.approx(lag_s, abs=1e-3)
    assert _loes_record(aa, aa, hold="none")[4] - base == pytest.approx(0.0, abs=1e-3)


def test_sensor_validation_names_the_field_and_the_rule():
    problems = sensor_problems({"kind": "pink", "correlation_s": 0.0, "level": -0.1,
                                "anti_alias_order": 0, "lvl": 1}, "s.toml", "noise.input")
    text = "\n".join(problems)
    assert "s.toml: noise.input.kind: must be one of white, gauss-markov, got 'pink'" in text
    assert "s.toml: noise.input.correlation_s: must be positive, got 0.0" in text
    assert "s.toml: noise.input.level: from 0 to 1.0, got -0.1" in text
    assert "s.toml: noise.input.anti_alias_order: from 1 to 8, got 0" in text
    assert "noise.input.lvl: unknown key (did you mean 'level'?)" in text
    assert len(problems) == 5
    assert sensor_problems({"level": 0.2, "input": {}}, "s.toml", ignore=("input",)) == []
    with pytest.raises(ValueError, match="Sensor: quantum: must be >= 0"):
        Sensor(quantum=-1.0)
    assert sensor_from_table({"kind": "gauss-markov", "correlation_s": 1, "std": 2}) == Sensor(
        kind="gauss-markov", correlation_s=1.0, std=2.0)
