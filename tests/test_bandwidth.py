"""Pitch-attitude bandwidth / phase delay and Gibson's dropback (bench.score.bandwidth) on cases
whose answers are known in closed form, and each edge of Gibson's region."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import loes
from bench.score import bandwidth as bw

# dense log grid: linear interpolation in log frequency between points 0.2 % apart errs by
# ~1e-6 relative on these smooth phases, so 1e-4 is a safe relative tolerance
W = np.logspace(-2, 2.5, 4000)
REL = 1e-4


@pytest.mark.parametrize("tau_s", [0.05, 0.1, 0.2])
def test_pure_delay_integrator_closed_form(tau_s):
    # theta/Fes = K e^(-tau s) / s, so q/Fes = K e^(-tau s): phase -90 deg - tau omega.
    # omega_180 = pi / (2 tau), -135 deg at pi / (4 tau), |theta| ~ 1/omega so +6 dB at
    # omega_180 / 10^(6/20); phi(2 omega_180) = -270 deg, so tau_p = tau / 2.
    out = bw.pitch_bandwidth(W, 3.0 * np.exp(-1j * W * tau_s))
    w180 = math.pi / (2 * tau_s)
    assert out["omega_180_rad_s"] == pytest.approx(w180, rel=REL)
    assert out["omega_bw_phase_rad_s"] == pytest.approx(math.pi / (4 * tau_s), rel=REL)
    assert out["omega_bw_gain_rad_s"] == pytest.approx(w180 / 10 ** (6 / 20), rel=REL)
    assert out["omega_bw_rad_s"] == out["omega_bw_phase_rad_s"]
    assert out["limited_by"] == "phase"
    assert out["tau_p_s"] == pytest.approx(tau_s / 2, rel=REL)
    assert out["level"] is None and out["level_reason"] == bw.NO_BANDWIDTH_LEVEL
    assert out["reasons"] == []


def test_gain_does_not_change_bandwidth():
    a = bw.pitch_bandwidth(W, np.exp(-0.1j * W))
    b = bw.pitch_bandwidth(W, 40.0 * np.exp(-0.1j * W))
    for key in ("omega_180_rad_s", "omega_bw_rad_s", "tau_p_s"):
        assert a[key] == pytest.approx(b[key], rel=1e-12)


def test_first_order_lag_never_reaches_180():
    # theta/Fes = 1 / (s (s + a)): phase -90 - atan(omega / a) > -180 deg at every omega;
    # -135 deg exactly at omega = a
    a = 2.0
    out = bw.pitch_bandwidth(W, 1.0 / (1j * W + a))
    assert out["omega_bw_phase_rad_s"] == pytest.approx(a, rel=REL)
    assert out["omega_180_rad_s"] is None and out["tau_p_s"] is None
    assert out["omega_bw_rad_s"] == out["omega_bw_phase_rad_s"]
    assert "does not reach -180 deg" in out["reasons"][0]


def test_tau_p_needs_twice_omega_180_on_the_grid():
    w = np.logspace(-1, 1, 200)  # omega_180 = 7.85 rad/s for tau = 0.2 s: 2 omega_180 > 10
    out = bw.pitch_bandwidth(w, np.exp(-0.2j * w))
    assert out["omega_180_rad_s"] == pytest.approx(math.pi / 0.4, rel=1e-3)
    assert out["tau_p_s"] is None
    assert "2 omega_180" in out["reasons"][-1]


def test_negative_stick_sense_is_refused_with_a_reason():
    out = bw.pitch_bandwidth(W, -np.exp(-0.1j * W))
    assert out["omega_bw_rad_s"] is None
    assert "not an attitude response" in out["reasons"][0]


def test_loes_bandwidth_matches_the_response_it_is_built_from():
    theta = loes.from_modal(0.6, 2.0, 0.8, 0.08)
    assert bw.loes_bandwidth(theta, W) == bw.pitch_bandwidth(W, loes.response(theta, W))


@pytest.mark.parametrize("bad", [np.array([1.0, 0.5]), np.array([0.0, 1.0])])
def test_bad_grid_raises(bad):
    with pytest.raises(ValueError, match="omega_rad_s"):
        bw.pitch_bandwidth(bad, np.ones(2, dtype=complex))


# --- dropback -------------------------------------------------------------------------------
def test_first_order_lead_lag_closed_form():
    # q/Fes = (T2 s + 1) / (Tq s + 1), T2 > Tq: the step jumps to T2/Tq and decays, so
    # q_peak/q_ss = T2/Tq; the attitude ramp leads by T2 - Tq, which is DB/q_ss
    t2, tq = 1.5, 0.4
    out = bw.dropback([t2, 1.0], [tq, 1.0])
    assert out["qpeak_over_qss"] == pytest.approx(t2 / tq, rel=1e-9)
    assert out["db_over_qss_s"] == pytest.approx(t2 - tq, abs=1e-6)  # e^-20 of a 1 s term


@pytest.mark.parametrize("zeta, omega, inv_t2, tau", [
    (0.612, 1.017, 0.512, 0.0474),  # the F-14 truth LOES (README)
    (0.7, 3.0, 1.2, 0.0),           # Gibson's form: tau = 0
    (1.1, 2.0, 4.0, 0.1),           # T_theta2 < 2 zeta / omega: negative dropback
])
def test_loes_dropback_closed_form(zeta, omega, inv_t2, tau):
    # DB/q_ss = T_theta2 - 2 zeta / omega - tau (module docstring; Gibson's T_theta2 -
    # 2 zeta_sp / omega_sp at tau = 0)
    theta = loes.from_modal(zeta, omega, inv_t2, tau, gain_b1=2.5)
    out = bw.loes_dropback(theta)
    assert out["db_over_qss_s"] == pytest.approx(1 / inv_t2 - 2 * zeta / omega - tau, abs=1e-6)
    # q_peak/q_ss against the closed-form step of (s + a) / (s^2 + 2 zeta w s + w^2), a = 1/T2:
    # q/q_ss = 1 - e^(-sigma t) [cos wd t + (sigma - w^2 / a) / wd sin wd t]
    t = np.linspace(0.0, out["hold_s"], 400001)
    if zeta < 1:
        sigma, wd = zeta * omega, omega * math.sqrt(1 - zeta**2)
        q = 1 - np.exp(-sigma * t) * (np.cos(wd * t)
                                      + (sigma - omega**2 / inv_t2) / wd * np.sin(wd * t))
    else:
        p1, p2 = np.roots([1.0, 2 * zeta * omega, omega**2])
        r1, r2 = (omega**2 / inv_t2) * (p1 + inv_t2) / (p1 * (p1 - p2)), \
                 (omega**2 / inv_t2) * (p2 + inv_t2) / (p2 * (p2 - p1))
        q = 1 + (r1 * np.exp(p1 * t) + r2 * np.exp(p2 * t)).real
    # the module samples 20001 points: its peak is within (dt^2 / 8) q'' of the true one
    assert out["qpeak_over_qss"] == pytest.approx(float(np.max(q)), abs=1e-6)


@pytest.mark.parametrize("zeta, omega, inv_t2, tau", [
    (0.612, 1.017, 0.512, 0.0474), (0.7, 3.0, 1.2, 0.0), (1.1, 2.0, 4.0, 0.1),
    (0.05, 6.0, 0.3, 0.2), (3.0, 0.5, 2.0, 0.0),
])
def test_loes_dropback_equals_the_simulated_step(zeta, omega, inv_t2, tau):
    # before / after the closed form (issue 28): the step simulated by scipy.signal.step on the
    # same grid and hold; DB/q_ss to the ODE solver's rounding, q_peak/q_ss on the same samples
    theta = loes.from_modal(zeta, omega, inv_t2, tau, gain_b1=2.5)
    b1, b0, a1, a0, tau_s = theta
    simulated = bw.dropback([b1, b0], [1.0, a1, a0], tau_s)
    closed = bw.loes_dropback(theta)
    assert closed["hold_s"] == pytest.approx(simulated["hold_s"], rel=1e-12)
    assert closed["db_over_qss_s"] == pytest.approx(simulated["db_over_qss_s"], rel=1e-9,
                                                    abs=1e-9)
    assert closed["qpeak_over_qss"] == pytest.approx(simulated["qpeak_over_qss"], rel=1e-9)
    assert closed["in_region"] == simulated["in_region"]


def test_a_double_pole_falls_back_to_the_simulated_step():
    theta = loes.from_modal(1.0, 2.0, 1.0, 0.05)
    b1, b0, a1, a0, tau_s = theta
    assert bw.loes_dropback(theta) == bw.dropback([b1, b0], [1.0, a1, a0], tau_s)


def test_delay_shifts_dropback_only():
    base = bw.loes_dropback(loes.from_modal(0.5, 2.0, 1.0, 0.0))
    late = bw.loes_dropback(loes.from_modal(0.5, 2.0, 1.0, 0.15))
    assert late["db_over_qss_s"] == pytest.approx(base["db_over_qss_s"] - 0.15, abs=1e-6)
    assert late["qpeak_over_qss"] == pytest.approx(base["qpeak_over_qss"], abs=1e-6)


def test_unstable_response_has_no_dropback():
    out = bw.dropback([1.0, 1.0], [1.0, -0.2, 1.0])
    assert out["db_over_qss_s"] is None and "unstable" in out["reason"]


@pytest.mark.parametrize("db, qr, inside, why", [
    (0.0, 1.0, True, "inside"),
    (0.3, 1.0, True, "inside"),          # lower corner of the sloped edge
    (0.3001, 1.0, False, "edge"),
    (0.18, 2.0, True, "inside"),         # on the edge from (0.3, 1) to (0.06, 3)
    (0.1801, 2.0, False, "edge"),
    (0.06, 3.0, True, "inside"),         # upper corner
    (0.0, 3.0, True, "inside"),
    (0.0, 3.001, False, "overshoot ratio above 3"),
    (-0.001, 2.0, False, "negative dropback"),
])
def test_gibson_region_edges(db, qr, inside, why):
    got, reason = bw.gibson_region(db, qr)
    assert got is inside
    assert why in reason


def test_pitch_criteria_of_a_loes_and_a_plant():
    theta = loes.from_modal(0.612, 1.017, 0.512, 0.0474)
    out = bw.pitch_criteria(theta, (W, loes.response(theta, W)), category="A")
    assert out["plant_bandwidth"]["omega_bw_rad_s"] == pytest.approx(
        out["loes_bandwidth"]["omega_bw_rad_s"], rel=1e-3)
    assert out["loes_dropback"]["in_region"] is False


@pytest.mark.parametrize("category", ["B", "C", None])
def test_gibson_region_not_applicable_outside_category_a(category):
    """Gibson's region is for Category A precision tracking: elsewhere the values stay and the
    region is 'not applicable' (issue #26)."""
    theta = loes.from_modal(0.612, 1.017, 0.512, 0.0474)
    a = bw.pitch_criteria(theta, category="A")["loes_dropback"]
    other = bw.pitch_criteria(theta, category=category)["loes_dropback"]
    assert other["db_over_qss_s"] == a["db_over_qss_s"]
    assert other["in_region"] is None and a["in_region"] is False
    assert other["region_reason"].startswith("region not applicable")
    assert bw.pitch_criteria(np.full(5, np.nan))["loes_dropback"] == {"reason": "no finite LOES"}


def test_pitch_criteria_says_when_the_loes_is_extrapolated():
    theta = loes.from_modal(1.3, 3.5, 0.77, 0.006)  # omega_180 far above a 10 rad/s fit band
    out = bw.pitch_criteria(theta, band_rad_s=(0.1, 10.0))
    assert out["loes_dropback"]["db_over_qss_s"] is not None
    assert "omega_180" in out["loes_bandwidth"]["extrapolated"]
    inside = bw.pitch_criteria(loes.from_modal(0.612, 1.017, 0.512, 0.0474),
                               band_rad_s=(0.1, 10.0))
    assert inside["loes_bandwidth"]["extrapolated"] is None


def test_study_evaluation_and_report_carry_the_pitch_criteria(tmp_path):
    import json

    from bench.report import page
    from bench.score import fq
    from tests.test_fq_report import GOOD, _hand_made_store

    with _hand_made_store(tmp_path) as store:
        (ev,) = fq.evaluate_study(store)
    json.dumps(ev, allow_nan=False)
    pc = ev["pitch_criteria"]
    # truth and median LOES are GOOD (4 of the 5 converged runs): zeta 0.7, omega 2, 1/T2 1,
    # tau 0.05, so DB/q_ss = 1 - 0.7 - 0.05 (closed form above)
    want = 1 / GOOD["inv_t"] - 2 * GOOD["zeta"] / GOOD["omega"] - GOOD["tau"]
    assert pc["truth"]["loes_dropback"]["db_over_qss_s"] == pytest.approx(want, abs=1e-6)
    # the stored plant response (0.1-10 rad/s) is the truth LOES with a lag: its bandwidth is
    # the LOES's to within the lag's phase (0.02 s: ~2 deg at 1.5 rad/s)
    assert pc["plant"]["omega_bw_rad_s"] == pytest.approx(
        pc["truth"]["loes_bandwidth"]["omega_bw_rad_s"], rel=0.05)
    doc = {"cases": [{"truth": {**store_truth(), "cost": 0.0}, "stats": _no_stats(),
                      "runs": 6, "converged": 5, "params": ev["params"]}]}
    row = page._case_table(doc, [ev])["rows"][0]
    assert "omega_BW" in row[-2][0] and f"DB/q_ss {want:.3f} s" in row[-1][0]


def store_truth():
    from tests.test_fq_report import GOOD, _loes_dict

    return _loes_dict(**GOOD)


def _no_stats():
    return {k: {"mean": None} for k in ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s")}


def test_verdict_command_shows_bandwidth_and_dropback(capsys):
    import json

    from bench.cli import main

    args = ["verdict", "--zeta", "0.612", "--omega", "1.017", "--tau", "0.0474",
            "--n-alpha", "3.2", "--category", "A"]
    assert main([*args, "--inv-t-theta2", "0.512", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    db = doc["pitch_criteria"]["loes_dropback"]["db_over_qss_s"]
    assert db == pytest.approx(1 / 0.512 - 2 * 0.612 / 1.017 - 0.0474, abs=1e-6)
    assert doc["pitch_criteria"]["loes_bandwidth"]["level"] is None
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "Gibson dropback, LOES: n/a (needs 1/T_theta2" in out
