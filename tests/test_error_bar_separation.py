"""Issue 22: the deterministic parts of a LOES fit's residual (the plant-LOES mismatch, the leakage
of a record not at rest) kept out of the noise the standard errors are built from, checked
against Monte Carlo scatter (seeded) on plants whose LOES is not exact."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from bench import loes, scenario
from bench.identify import covariance as colcov
from bench.identify import czt_eem_oem, fft_ls, time_oe
from bench.identify.base import Settings, hold_factor
from bench.inputs import make_input
from bench.noise import add_noise, run_rng
from bench.plants import tf
from bench.record import Record
from bench.study.prepare import prepare
from tests.conftest import ROOT

DT = 1.0 / 32.0
# a short-period LOES (zeta 0.5, omega 2.9 rad/s, 1/T_theta2 1, 20 ms) behind a stick prefilter
# (s + 2) / (s + 4) and a 16.7 rad/s actuator: a mismatch no LOES parameter can absorb
MISMATCHED = {"kind": "tf", "gain": 1.0, "num_factors": [1.0, 2.0],
              "den_factors": [[0.5, 2.9], 4.0, 16.7], "delay_s": 0.02}


def _gauss_markov(rng, correlation_s, size):
    phi = np.exp(-DT / correlation_s)
    return scipy.signal.lfilter([np.sqrt(1 - phi**2)], [1.0, -phi], rng.standard_normal(size),
                                zi=[phi * rng.standard_normal()])[0]


def test_noise_spectrum_is_the_noise_alone_on_a_mismatched_record_not_at_rest():
    # 30 s record, a 3-2-1-1 from 26 s: the plant is still moving at its end (leakage), and its
    # LOES (the plant without prefilter and actuator) leaves a mismatch
    t = np.arange(int(30.0 / DT)) * DT
    u = make_input("3211", t, pulse_s=0.55, start_s=26.0)
    y = tf.build(MISMATCHED).simulate(t, u).outputs
    assert abs(y[-1]) > 0.1 * np.max(np.abs(y))
    lo = loes.from_modal(0.5, 2.9, 1.0, 0.02, gain_b1=0.5 / 16.7)  # the low-frequency gain

    def response(w):
        return loes.response(lo, w) * hold_factor(w, DT, "zoh")

    rng = np.random.default_rng(22)
    level = 0.1 * np.sqrt(np.mean(y**2))
    est, raw = [], []
    for _ in range(200):
        v = level * _gauss_markov(rng, 0.5, len(t))
        spec = colcov.noise_spectrum(u, y + v, DT, response)
        est.append(spec.phi)
        r = np.fft.rfft(y + v)[1:len(spec.phi) + 1] - response(spec.omega_rad_s) * np.fft.rfft(u)[
            1:len(spec.phi) + 1]
        raw.append(np.abs(r) ** 2 / len(t))
    a = np.exp(-DT / 0.5)
    true = level**2 * (1 - a**2) / np.abs(1 - a * np.exp(-1j * spec.omega_rad_s * DT)) ** 2
    band = (spec.omega_rad_s >= 0.1) & (spec.omega_rad_s <= 10.0)
    ratio = np.mean(est, axis=0)[band] / true[band]
    # 200 records, ~10 real degrees of freedom each: the mean is good to ~3 % (1 sigma) per bin.
    # Measured: 0.80 at the lowest bin (0.21 rad/s: its window lies above it, where the 0.5 s
    # spectrum has fallen), 0.85-1.11 above; the bound states that, it is not the estimate's
    assert ratio[0] > 0.75 and np.all((ratio[1:] > 0.8) & (ratio[1:] < 1.2)), np.round(ratio, 2)
    # the residual's own spectrum (what colores takes for the noise) is not: the check can fail
    assert np.max(np.mean(raw, axis=0)[band] / true[band]) > 2.0


@pytest.mark.slow
def test_time_oe_coloured_bound_on_a_mismatched_plant_under_white_noise():
    # 6 s 3-2-1-1 (pulse 0.55 s), white 5 %: the LOES mismatch dominates the residual; 80 runs
    # (seed 7): a ratio is good to ~8 % (1 sigma)
    t = np.arange(int(6.0 / DT)) * DT
    u = make_input("3211", t, pulse_s=0.55, start_s=1.0)
    y = tf.build(MISMATCHED).simulate(t, u).outputs
    rng = np.random.default_rng(7)
    level = 0.05 * np.sqrt(np.mean(y**2))
    theta, se_new, se_old = [], [], []
    for _ in range(80):
        rec = Record(t, u, y + level * rng.standard_normal(len(t)), "zoh")
        est = time_oe.identify(rec)
        assert est.converged
        _, sens = time_oe.simulate(est.theta, t, u, "zoh")
        resid = rec.outputs - time_oe.simulate(est.theta, t, u, "zoh")[0]
        theta.append(est.theta)
        se_new.append(est.std_theta)
        se_old.append(np.sqrt(np.diag(time_oe.covariances(sens, resid)[1])))  # colores
    scatter = np.std(theta, axis=0, ddof=1)
    new, old = scatter / np.mean(se_new, axis=0), scatter / np.mean(se_old, axis=0)
    assert np.all((new > 0.8) & (new < 1.4)), new
    assert np.min(old) < 0.7, old       # the residual's own spectrum counts the mismatch


@pytest.mark.slow
def test_czt_bound_on_the_f16_record_not_at_rest():
    # JSBSim F-16 3-2-1-1, 30 s, white 10 % (scenarios/f16_3211.toml): the record does not end
    # at rest (q at 30 s about 1.6 % of its peak); 100 runs of the scenario's own seeds
    sc = scenario.load(ROOT / "scenarios" / "f16_3211.toml")
    case = next(c for c in sc.cases if c.params["noise.level"] == 0.1
                and c.identify["method"] == "czt-eem-oem")
    prep = prepare(case, sc.base_dir)
    theta, se, se_mismatch_only = [], [], []
    omega = np.linspace(0.1, 10.0, 200)
    for k in range(100):
        u, y = add_noise(run_rng(sc.seed, case.record_key, k), prep.clean.inputs,
                         prep.clean.outputs, 0.1)
        rec = Record(prep.time_s, u, y, prep.clean.hold)
        est = czt_eem_oem.identify(rec, Settings())
        if not est.converged:
            continue
        uu, yy = czt_eem_oem.record_transforms(rec, omega)
        _, jac, resid, *_ = czt_eem_oem.oem(uu, yy, omega, est.theta, tau_max_s=0.3)
        stack = czt_eem_oem._stack
        old = colcov.covariances(stack(jac), stack(resid),
                                 czt_eem_oem.noise_kernel_factor(len(u), rec.dt, omega),
                                 omega, len(u) * rec.dt,
                                 czt_eem_oem._mismatch_directions(omega, uu, 5))
        theta.append(est.theta)
        se.append(est.std_theta)
        se_mismatch_only.append(np.sqrt(np.diag(old["cov_coloured"])))
    assert len(theta) >= 95
    scatter = np.std(theta, axis=0, ddof=1)
    new, old = scatter / np.mean(se, axis=0), scatter / np.mean(se_mismatch_only, axis=0)
    assert np.all((new > 0.8) & (new < 1.25)), new
    assert np.min(old) < 0.75, old      # the leakage counted as noise: bars too large


@pytest.mark.slow
def test_fft_ls_noise_bound_on_a_sweep():
    # 40 s log sweep 0.3-12 rad/s, white 10 %, 100 runs (seed 9)
    t = np.arange(int(40.0 / DT)) * DT
    u = make_input("sweep", t, freq_start_rad_s=0.3, freq_end_rad_s=12.0, sweep_s=34.0,
                   law="log", start_s=1.0)
    y = tf.build(MISMATCHED).simulate(t, u).outputs
    rng = np.random.default_rng(9)
    level = 0.1 * np.sqrt(np.mean(y**2))
    theta, se = [], []
    for _ in range(100):
        est = fft_ls.identify(Record(t, u, y + level * rng.standard_normal(len(t)), "zoh"))
        if est.converged:
            theta.append(est.theta)
            se.append(est.std_theta)
    assert len(theta) >= 90
    ratio = np.std(theta, axis=0, ddof=1) / np.mean(se, axis=0)
    assert np.all((ratio > 0.75) & (ratio < 1.33)), ratio
