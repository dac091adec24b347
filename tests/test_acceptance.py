"""The bench's acceptance rule (bench.score.acceptance): every category at its boundary for the q
form and the roll (p) and Dutch-roll (beta) forms, and a plugin outside the package whose
doctored "converged" estimates the bench refuses, in a study and in ``identify``; a plugin's
bug is a failed run of category ``bug`` with its traceback, and the study exits 1."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from bench import loes
from bench.identify.base import Estimate
from bench.plants import tf
from bench.score import acceptance
from bench.score.acceptance import BOUND_TOL, Decision, judge
from bench.study.store import Store
from tests.test_plugins import ROOT, _bench, _distribution

BAND = (0.1, 10.0)
GOOD_Q = loes.from_modal(0.7, 2.0, 0.5, 0.1)   # zeta, omega, 1/T_theta2, tau


def _est(theta, form="q", std=None, converged=True, reason="ok"):
    theta = np.asarray(theta, dtype=float)
    std = np.full(len(theta), 0.01) if std is None else np.asarray(std, dtype=float)
    return Estimate("test", theta, std, np.diag(std**2), 0.0, 3, converged, reason, BAND,
                    form=form)


def _q(**changes):
    theta = GOOD_Q.copy()
    for name, value in changes.items():
        theta[loes.PARAMS.index(name)] = value
    return theta


def _judge(theta, form="q", tau_max_s=0.3, record_s=30.0, **kw):
    return judge(_est(theta, form, **kw), tau_max_s=tau_max_s, record_s=record_s)


def test_a_good_q_estimate_is_accepted():
    assert _judge(GOOD_Q) == Decision(True)


def test_identifier_failed_is_its_own_not_converged():
    d = _judge(GOOD_Q, converged=False, reason="iteration limit (60)")
    assert d.refusal == "identifier_failed" and d.detail == "iteration limit (60)"


def test_not_finite():
    assert _judge(_q(b0=np.nan)).refusal == "not_finite"
    assert _judge(_q(a1=np.inf)).refusal == "not_finite"


def test_unstable_at_its_boundary_q():
    # a1 < 0: a root in the right half plane; a1 = 0 is stable (closed left half plane) and
    # an artificial bound of the fit instead
    d = _judge(_q(a1=-1e-6))
    assert d.refusal == "unstable" and "right half plane" in d.detail
    assert _judge(_q(a1=0.0)).refusal == "on_bound"
    assert _judge(_q(a0=-1.0)).refusal == "unstable"


def test_on_bound_q_lower_bounds():
    # a0 = 1e-9 and a1 = 0 are the fit's artificial floors (bench.loes.LOWER): within BOUND_TOL
    assert _judge(_q(a0=1e-9)).refusal == "on_bound"
    assert "a0 1e-09 at its lower bound 1e-09 (within 1e-06)" in _judge(_q(a0=1e-9)).detail
    assert _judge(_q(a1=0.9 * BOUND_TOL)).refusal == "on_bound"
    # just above the tolerance a1 is off the bound (zeta 2.8e-7: poles in the band, accepted)
    assert _judge(_q(a1=1.1 * BOUND_TOL)).accepted
    # a0 just above its tolerance is off the bound, and its pole (1.4e-3 rad/s) outside the band
    assert _judge(_q(a0=1e-9 + 2 * BOUND_TOL)).refusal == "pole_outside_band"


def test_tau_zero_counts_and_tau_max_is_on_bound():
    assert _judge(_q(tau_s=0.0)).accepted          # physical: a delay of 0 counts
    assert _judge(_q(tau_s=0.3)).refusal == "on_bound"
    assert "tau_s 0.3 at or beyond tau_max_s 0.3" in _judge(_q(tau_s=0.3)).detail
    assert _judge(_q(tau_s=0.3 - 0.9 * BOUND_TOL)).refusal == "on_bound"
    assert _judge(_q(tau_s=0.3 - 2 * BOUND_TOL)).accepted
    # beyond tau_max (an identifier that does not bound its delay): held to the same bound
    assert _judge(_q(tau_s=0.5)).refusal == "on_bound"
    # tau_max_s = 0 fixes the delay: at 0 it is neither on a bound nor without an error bar
    assert _judge(_q(tau_s=0.0), tau_max_s=0.0, std=[0.01] * 4 + [0.0]).accepted


def test_delay_beyond_record():
    d = _judge(_q(tau_s=30.0), tau_max_s=2.0, record_s=30.0)
    assert d.refusal == "delay_beyond_record" and "tau_s 30 s >= record 30 s" in d.detail
    assert _judge(_q(tau_s=1.5), tau_max_s=2.0, record_s=1.51).accepted


def test_pole_outside_band_caps_zeta_near_five():
    # factor 1 on 0.1-10 rad/s: at omega = 1 rad/s (the band's centre) both real poles are in
    # the band up to zeta = (10 + 0.1) / 2 = 5.05 (poles 0.1 and 10 rad/s)
    assert acceptance.BAND_FACTOR == 1.0
    assert _judge(loes.from_modal(5.04, 1.0, 0.5, 0.1)).accepted
    d = _judge(loes.from_modal(5.06, 1.0, 0.5, 0.1))
    assert d.refusal == "pole_outside_band" and "outside [0.1, 10] rad/s" in d.detail
    # a double pole at the band's edges
    assert _judge(loes.from_modal(1.0, 0.1 * (1 + 1e-9), 0.5, 0.1)).accepted
    assert _judge(loes.from_modal(1.0, 0.0999, 0.5, 0.1)).refusal == "pole_outside_band"
    assert _judge(loes.from_modal(0.7, 10.01, 0.5, 0.1)).refusal == "pole_outside_band"


def test_non_minimum_phase_q():
    # 1/T_theta2 = b0 / b1 > 0 is the q form's sign condition; b0 = 0 (a zero at the origin)
    # is on the boundary and passes
    d = _judge(_q(b0=-1e-3))
    assert d.refusal == "non_minimum_phase" and "output q" in d.detail
    assert _judge(_q(b0=0.0)).accepted
    # a negative gain with its zero in the left half plane is minimum phase
    assert _judge(-GOOD_Q * np.array([1, 1, -1, -1, -1])).accepted


def test_bad_standard_error():
    assert _judge(GOOD_Q, std=[0.01, 0.0, 0.01, 0.01, 0.01]).refusal == "bad_standard_error"
    assert _judge(GOOD_Q, std=[0.01, np.nan, 0.01, 0.01, 0.01]).refusal == "bad_standard_error"
    assert _judge(GOOD_Q, std=[0.01, -1e-3, 0.01, 0.01, 0.01]).refusal == "bad_standard_error"
    # a delay the identifier held fixed (standard error exactly 0): no error bar to judge
    assert _judge(GOOD_Q, std=[0.01] * 4 + [0.0]).accepted


# the roll form p: l_p / (s + 1/t_r_s) e^(-tau_p_s s)
GOOD_P = np.array([2.6, 0.45, 0.08])


def test_p_form_every_category():
    assert _judge(GOOD_P, "p").accepted
    assert _judge([2.6, np.nan, 0.08], "p").refusal == "not_finite"
    assert _judge([2.6, -0.45, 0.08], "p").refusal == "unstable"
    assert _judge([2.6, 1e-6, 0.08], "p").refusal == "on_bound"        # t_r_s's floor
    assert _judge([2.6, 0.45, 0.3], "p").refusal == "on_bound"         # tau_max_s
    assert _judge([2.6, 0.45, 0.0], "p").accepted                      # tau = 0 counts
    assert _judge([2.6, 0.45, 31.0], "p", tau_max_s=2.0).refusal == "delay_beyond_record"
    # pole 1/t_r at the band's edges: t_r = 10 s is 0.1 rad/s, t_r = 0.1 s is 10 rad/s
    assert _judge([2.6, 10.0 * (1 - 1e-9), 0.08], "p").accepted
    assert _judge([2.6, 10.01, 0.08], "p").refusal == "pole_outside_band"
    assert _judge([2.6, 0.0999, 0.08], "p").refusal == "pole_outside_band"
    # the roll form declares no sign condition: a negative l_p is a sign convention
    assert _judge([-2.6, 0.45, 0.08], "p").accepted
    assert _judge(GOOD_P, "p", std=[0.01, 0.0, 0.01]).refusal == "bad_standard_error"
    assert _judge(GOOD_P, "p", converged=False).refusal == "identifier_failed"


def test_beta_form_damping_bounds():
    good = np.array([0.02, 0.3, 0.2, 2.5, 0.05])   # b1_beta, b0_beta, zeta_d, omega_d, tau
    assert _judge(good, "beta").accepted
    assert _judge([0.02, 0.3, 0.0, 2.5, 0.05], "beta").refusal == "on_bound"   # zeta_d = 0
    assert _judge([0.02, 0.3, -0.01, 2.5, 0.05], "beta").refusal == "unstable"
    assert _judge([0.02, 0.3, 0.2, 12.0, 0.05], "beta").refusal == "pole_outside_band"
    assert _judge([0.02, -0.3, 0.2, 2.5, 0.05], "beta").accepted   # no sign condition


def test_a_malformed_estimate_is_not_judged():
    with pytest.raises(ValueError, match="must have the form 'q''s 5 parameters"):
        _judge([1.0, 2.0, 3.0])


def test_decision_rules():
    with pytest.raises(ValueError, match="accepted exactly when it has no refusal"):
        Decision(True, "unstable")
    with pytest.raises(ValueError, match="refusal must be one of"):
        Decision(False, "odd")
    assert str(acceptance.failure("bug", "IndexError: list index\n out of range")) == \
        "refused: bug: IndexError: list index out of range"


# --- a plugin outside the package ------------------------------------------------------------

PLUGIN = '''
"""czt-eem-oem's fit with its flags doctored: what a careless plugin would report."""

from bench.checks import Param
from bench.identify import czt_eem_oem
from bench.identify.base import Settings

DESCRIPTION = "czt-eem-oem's fit, doctored and called converged (acceptance test)"
SETTINGS = (Param("doctor", str, "none", "what to do to the fit",
                  choices=("none", "unstable", "on_bound", "bug")),)


def identify(record, settings):
    if settings.doctor == "bug":
        return [][1]  # a plugin's bug: IndexError
    est = czt_eem_oem.identify(record, Settings(band_rad_s=settings.band_rad_s,
                                                points=settings.points,
                                                tau_max_s=settings.tau_max_s))
    theta = est.theta.copy()
    if settings.doctor == "unstable":
        theta[2] = -abs(theta[2])
    elif settings.doctor == "on_bound":
        theta[3] = 1e-9
    est.theta, est.converged, est.reason, est.method = theta, True, "doctored", "doctored"
    return est
'''

SCENARIO = """\
schema_version = 1
name = "doctored"
seed = 5
seeds = {seeds}

[plant]
kind = "tf"
num = [0.4, 0.2]
den = [1.0, 0.9, 2.0]
delay_s = 0.1

[input]
kind = "3211"
pulse_s = 1.0

[record]
rate_hz = 32.0
duration_s = 30.0

[noise]
level = 0.1

[identify]
method = "doctored"
points = 100

[matrix]
"identify.doctor" = {doctors}
"""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    return _distribution(tmp_path_factory.mktemp("doctored"), "loes-doctored", PLUGIN,
                         "[loes_bench.identifiers]\ndoctored = loes_demo_plugin:identify\n")


def _study(site, tmp_path, doctors, seeds, *extra):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(seeds=seeds, doctors=json.dumps(doctors)))
    out = tmp_path / "out"
    proc = _bench(["run", path, "--out", out, "--json", "-", "--workers", "1", *extra], [site],
                  tmp_path)
    return proc, out


@pytest.mark.slow
def test_the_bench_refuses_a_plugins_doctored_estimates_in_a_study(site, tmp_path):
    seeds = 4
    proc, out = _study(site, tmp_path, ["none", "unstable", "on_bound"], seeds)
    assert proc.returncode == 0, proc.stderr      # refusals are not failures
    doc = json.loads(proc.stdout)
    cases = {c["params"]["identify.doctor"]: c for c in doc["cases"]}
    assert cases["none"]["converged"] == seeds and cases["none"]["refused"] == {}
    assert cases["unstable"]["converged"] == 0 and cases["unstable"]["refused"] == {
        "unstable": seeds}
    assert cases["on_bound"]["converged"] == 0 and cases["on_bound"]["refused"] == {
        "on_bound": seeds}
    assert cases["unstable"]["stats"]["zeta"]["n"] == 0
    assert "estimates refused by the acceptance rule (unstable 4)" in proc.stderr
    with Store.open_existing(out) as store:
        runs = {(r.case_index, r.run_index): r for r in store.run_results()}
    refused = [r for r in runs.values() if not r.accepted]
    assert len(refused) == 2 * seeds
    for r in refused:     # the identifier said converged; the values stay in the store
        assert r.identifier_converged and r.failure is None and r.reason == "doctored"
        assert r.estimate["a1"] < 0 if r.refusal == "unstable" else r.estimate["a0"] == 1e-9
    assert "a0 1e-09 at its lower bound 1e-09 (within 1e-06)" in next(
        r.refusal_detail for r in refused if r.refusal == "on_bound")
    _assert_report_statistics_from_runs_csv(out, doc, seeds)


def _assert_report_statistics_from_runs_csv(out, doc, seeds):
    """The report's statistics from runs.csv (:func:`recompute_from_runs_csv`); counting the
    refused a0 = 1e-9 estimates would have changed them."""
    rows = recompute_from_runs_csv(out)
    assert len(rows) == len(doc["cases"]) * seeds
    assert json.loads((out / "results.json").read_text())["cases"] == doc["cases"]
    # the refused a0 = 1e-9 estimates would move omega's mean if they were counted
    on_bound = next(c for c in doc["cases"] if c["params"]["identify.doctor"] == "on_bound")
    omegas = [float(r["est_omega_rad_s"]) for r in rows
              if r["refusal"] == "on_bound"]
    assert on_bound["stats"]["omega_rad_s"]["n"] == 0 and len(omegas) == seeds
    assert max(omegas) < 1e-4


def recompute_from_runs_csv(out) -> list[dict]:
    """Every case's mean and std of each quantity in ``out/results.json``, recomputed from the
    accepted rows of ``out/runs.csv``, are the report's; every refused row is in the table with
    its reason and its (finite where the identifier gave one) values. Returns the rows."""
    with (out / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    doc = json.loads((out / "results.json").read_text())
    assert len(rows) == sum(c["runs"] for c in doc["cases"])
    for index, case in enumerate(doc["cases"]):
        mine = [r for r in rows if int(r["case_index"]) == index]
        ok = [r for r in mine if r["accepted"] == "True"]
        assert len(ok) == case["converged"]
        for r in mine:
            assert (r["refusal"] == "") == (r["accepted"] == "True")
        for key, stat in case["stats"].items():
            x = np.array([float(r[f"est_{key}"]) for r in ok if r[f"est_{key}"] != ""])
            assert stat["n"] == len(x)
            if len(x) == 0:
                assert stat["mean"] is None
                continue
            assert stat["mean"] == pytest.approx(float(np.mean(x)), rel=1e-12, abs=1e-15)
            if len(x) > 1 and stat["std"] > 0:
                assert stat["std"] == pytest.approx(float(np.std(x, ddof=1)), rel=1e-9)
            refused = [float(r[f"est_{key}"]) for r in mine
                       if r["accepted"] != "True" and r[f"est_{key}"] != ""]
            assert all(math.isfinite(v) for v in refused)
        assert sum(1 for r in mine if r["refusal"] not in ("", "identifier_failed", "bug")) == \
            sum(n for k, n in case["refused"].items() if k not in ("identifier_failed", "bug"))
    return rows


REPORTS = sorted(p.parent for p in (ROOT / "reports").glob("*/results.json"))


@pytest.mark.parametrize("out", REPORTS, ids=[p.name for p in REPORTS])
def test_committed_reports_recompute_from_their_runs_csv(out):
    # a report made by the bench's acceptance rule (its cases count "refused") carries runs.csv
    # and its statistics are those of the accepted rows; older reports are regenerated by the
    # lead (docs/accept.md)
    doc = json.loads((out / "results.json").read_text())
    if not all("refused" in c for c in doc["cases"]):
        pytest.skip(f"{out.name}: made before the acceptance rule; regenerate it")
    recompute_from_runs_csv(out)


@pytest.mark.slow
def test_a_plugins_bug_is_loud_with_its_traceback(site, tmp_path):
    proc, out = _study(site, tmp_path, ["bug"], 2)
    assert proc.returncode == 1, proc.stderr
    assert "2 of 2 runs failed (bug 2); first: failed: bug: IndexError" in proc.stderr
    assert "runs failed (bug): exit 1 (--allow-failures keeps exit 0)" in proc.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["cases"][0]["refused"] == {"bug": 2}
    assert doc["cases"][0]["failed_runs"]["kinds"] == {"bug": 2}
    with Store.open_existing(out) as store:
        runs = store.run_results()
    assert all(r.refusal == "bug" and r.failure == "bug" for r in runs)
    assert "Traceback (most recent call last)" in runs[0].traceback
    assert "IndexError: list index out of range" in runs[0].traceback
    assert "(FAILED RUNS)" in (out / "summary.md").read_text()
    again, _ = _study(site, tmp_path, ["bug"], 2, "--fresh", "--allow-failures")
    assert again.returncode == 0, again.stderr


@pytest.mark.slow
def test_identify_refuses_a_doctored_estimate_and_shows_a_bug(site, tmp_path):
    time_s = np.arange(30 * 32) / 32.0
    u = np.where((time_s >= 1) & (time_s < 4), 1.0, 0.0) - np.where(
        (time_s >= 4) & (time_s < 6), 1.0, 0.0)
    y = tf.build({"kind": "tf", "num": [0.4, 0.2], "den": [1.0, 0.9, 2.0],
                  "delay_s": 0.1}).simulate(time_s, u).outputs
    data = tmp_path / "rec.csv"
    data.write_text("t,u,q\n" + "".join(f"{a:.17g},{b:.17g},{c:.17g}\n" for a, b, c in zip(
        time_s, u, y, strict=True)))
    base = ["identify", data, "--time", "t", "--input", "u", "--output", "q", "--hold", "zoh",
            "--method", "doctored", "--points", "100"]
    honest = _bench([*base, "--json", "-"], [site], tmp_path)
    assert honest.returncode == 0, honest.stderr
    assert json.loads(honest.stdout)["accepted"] is True
    for doctor in ("unstable", "on_bound"):
        proc = _bench([*base, "--doctor", doctor, "--json", "-"], [site], tmp_path)
        assert proc.returncode == 1, proc.stderr
        doc = json.loads(proc.stdout)
        assert doc["identifier_converged"] is True and doc["converged"] is False
        assert doc["refusal"] == doctor
        assert f"refused: {doctor}: " in proc.stderr and "Traceback" not in proc.stderr
    bug = _bench([*base, "--doctor", "bug"], [site], tmp_path)
    assert bug.returncode == 1
    assert "Traceback (most recent call last)" in bug.stderr
    assert "IndexError: list index out of range" in bug.stderr
    assert "refused: bug: identifier 'doctored' raised IndexError" in bug.stderr


@pytest.mark.slow
def test_runs_failed_in_the_plant_are_loud(tmp_path, monkeypatch, capsys):
    # the plant of every odd run fails to simulate (as a JSBSim trim or an FMU step would, a
    # PlantError): the study finishes, names the count and the first reason, exits 1
    from bench import cli
    from bench.errors import PlantError
    from bench.study import harness

    flown = harness._flown

    def failing(prep, rng):  # the run's SeedSequence entropy is [seed, record, run_index]
        if rng.bit_generator.seed_seq.entropy[-1] % 2 == 1:
            raise PlantError("the plant diverged (test)")
        return flown(prep, rng)

    monkeypatch.setattr(harness, "_flown", failing)
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(seeds=4, doctors='["none"]').replace(
        'method = "doctored"', 'method = "czt-eem-oem"').replace(
        '"identify.doctor" = ["none"]', '"noise.level" = [0.1]'))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    doc = json.loads((out / "results.json").read_text())
    failed = doc["cases"][0]["failed_runs"]
    assert failed["kinds"] == {"simulation": 2} and failed["loud"] == 2
    assert ("2 of 4 runs failed (simulation 2); first: failed: simulation: the plant diverged "
            "(test)") in err
    assert "runs failed (simulation): exit 1" in err
    assert doc["cases"][0]["refused"] == {}      # no estimate to refuse: a failure
    assert "(FAILED RUNS)" in (out / "summary.md").read_text()
    assert cli.main(["run", str(path), "--out", str(out), "--workers", "1", "--fresh",
                     "--allow-failures"]) == 0


def test_time_oe_respects_tau_max():
    # time-oe used to fit its delay unbounded (--tau-max ignored): a 0.19 s plant delay with
    # tau_max_s = 0.1 now stops on the bound, and the bench refuses that estimate (on_bound)
    from bench import inputs
    from bench.identify import time_oe
    from bench.identify.base import Settings
    from bench.record import Record

    t = np.arange(0, 30, 1 / 32)
    u = inputs.three_two_one_one(t, 1.0, 1.5, 1.0)
    y = tf.build({"kind": "tf", "num": [1.0, 0.5], "den": [1.0, 2.8, 4.0],
                  "delay_s": 0.19}).simulate(t, u).outputs
    rec = Record(t, u, y, "zoh")
    free = time_oe.identify(rec, Settings(tau_max_s=0.3))
    assert free.params["tau_s"] == pytest.approx(0.19, abs=1e-3)
    assert judge(free, tau_max_s=0.3, record_s=rec.duration_s).accepted
    bounded = time_oe.identify(rec, Settings(tau_max_s=0.1))
    assert bounded.params["tau_s"] <= 0.1
    assert judge(bounded, tau_max_s=0.1, record_s=rec.duration_s).refusal == "on_bound"
