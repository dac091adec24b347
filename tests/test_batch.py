"""Batched czt-eem-oem (bench.identify.batch) against one identification at a time, and the
harness's batched chunk against run_one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench import scenario
from bench.identify import batch, czt_eem_oem
from bench.identify.base import Settings, record_transforms, uniform_grid
from bench.noise import add_noise, run_rng
from bench.record import Record
from bench.study import harness
from bench.study.prepare import prepare

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def f14_runs():
    """25 noisy runs (10 % white output noise, seeds 0..24 of the scenario) of the F-14 3-2-1-1."""
    sc = scenario.load(ROOT / "scenarios" / "f14_3211.toml")
    case = next(c for c in sc.cases if c.params["noise.level"] == 0.1
                and c.identify["method"] == "czt-eem-oem")
    prep = prepare(case, sc.base_dir)
    records = []
    for k in range(25):
        u, y = add_noise(run_rng(sc.seed, case.record_key, k), prep.clean.inputs,
                         prep.clean.outputs, 0.1)
        records.append(Record(prep.time_s, u, y, prep.clean.hold))
    return sc, prep, records


def _assert_same(one, many):
    # the tolerance of issue 28: max(1e-9 relative, 1e-3 standard errors) on every estimate and
    # standard error; the same convergence decision
    assert many.converged == one.converged
    assert many.reason == one.reason
    se = one.std_error
    for name, value in one.params.items():
        tol = max(1e-9 * abs(value), 1e-3 * se[name])
        assert many.params[name] == pytest.approx(value, abs=tol), name
    for name, value in se.items():
        assert many.std_error[name] == pytest.approx(value, rel=1e-9, abs=1e-3 * value), name
    assert many.cost == pytest.approx(one.cost, rel=1e-9)


def test_transforms_equal_one_record_at_a_time(f14_runs):
    # one Chirp-Z transform of the stacked records: the same FFTs row by row
    _, _, records = f14_runs
    omega = uniform_grid((0.1, 10.0), 200)
    u, y = batch.transforms(records[:5], omega)
    for k, rec in enumerate(records[:5]):
        u1, y1 = record_transforms(rec, omega)
        np.testing.assert_allclose(u[k], u1, rtol=1e-13, atol=1e-15 * np.abs(u1).max())
        np.testing.assert_allclose(y[k], y1, rtol=1e-13, atol=1e-15 * np.abs(y1).max())


def test_batch_equals_one_at_a_time_on_25_noisy_f14_runs(f14_runs):
    _, _, records = f14_runs
    settings = Settings()
    many = batch.identify_batch(records, settings)
    assert len(many) == 25
    for rec, est in zip(records, many, strict=True):
        one = czt_eem_oem.identify(rec, settings)
        _assert_same(one, est)
        # and bit for bit (the batch's docstring says why it can be)
        np.testing.assert_array_equal(est.theta, one.theta)
        np.testing.assert_array_equal(est.std_theta, one.std_theta)
        assert est.iterations == one.iterations and est.extra == one.extra


def test_a_runs_numbers_do_not_depend_on_its_batch(f14_runs):
    # chunks of another size (a parallel study's) give the same bits
    _, _, records = f14_runs
    whole = batch.identify_batch(records[:9], Settings())
    parts = [e for i in range(0, 9, 4) for e in batch.identify_batch(records[i:min(i + 4, 9)],
                                                                      Settings())]
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(a.cov, b.cov)


def test_batch_with_white_covariance_and_tight_delay_bound(f14_runs):
    # a delay bound the fit meets: those runs take the active-set step one at a time
    _, _, records = f14_runs
    settings = Settings(tau_max_s=0.02, options={"covariance": "white"})
    many = batch.identify_batch(records[:8], settings)
    for rec, est in zip(records[:8], many, strict=True):
        _assert_same(czt_eem_oem.identify(rec, settings), est)


def test_records_on_other_grids_are_identified_one_at_a_time(f14_runs):
    _, _, records = f14_runs
    short = Record(records[1].time_s[:-32], records[1].inputs[:-32], records[1].outputs[:-32],
                   records[1].hold)
    many = batch.identify_batch([records[0], short], Settings())
    _assert_same(czt_eem_oem.identify(short, Settings()), many[1])


def test_failed_run_hands_back_its_exception():
    t = np.arange(320) / 32.0
    flat = Record(t, np.zeros_like(t), np.zeros_like(t), "zoh")
    out = batch.identify_batch([flat, flat], Settings())
    for res in out:
        try:
            czt_eem_oem.identify(flat, Settings())
        except Exception as exc:  # noqa: BLE001 - whatever one at a time raises
            assert type(res) is type(exc)
        else:
            assert res.converged is False or np.all(np.isfinite(res.theta))


def test_harness_chunk_equals_run_one(f14_runs):
    sc, prep, _ = f14_runs
    rows = [r.to_row() for r in harness.run_chunk(prep, sc.seed, list(range(6)))]
    for k, row in enumerate(rows):
        one = harness.run_one(prep, sc.seed, k).to_row()
        assert (row["case_index"], row["run_index"]) == (one["case_index"], k)
        assert row["converged"] == one["converged"] and row["reason"] == one["reason"]
        for name, value in one["estimate"].items():
            se = one["std_error"][name]
            assert row["estimate"][name] == pytest.approx(value, abs=max(1e-9 * abs(value),
                                                                         1e-3 * se))
        assert set(row["extra"]) == set(one["extra"])


def test_form_output_error_evaluates_each_point_once_with_the_same_fit():
    # before / after (issue 28): least_squares with the residual and the Jacobian evaluated
    # separately, as form_oem did, against the shared evaluation it does now: the same fit
    import scipy.optimize

    from bench import forms

    sc = scenario.load(ROOT / "scenarios" / "studies" / "q_nz.toml")
    case = next(c for c in sc.cases if c.identify.get("form") == "q+nz"
                and c.identify["method"] == "czt-eem-oem")
    prep = prepare(case, sc.base_dir)
    row_record = harness._measured(run_rng(sc.seed, case.record_key, 0), prep, prep.clean)
    form = forms.get("q+nz")
    omega = uniform_grid(case.settings.band_rad_s, case.settings.points)
    u, ys = record_transforms(row_record, omega)
    ys = np.atleast_2d(ys)
    weights = 1.0 / np.sqrt(np.mean(np.abs(ys) ** 2, axis=1))
    tau_grid = np.arange(0.0, 0.3 + 0.00125, 0.0025)
    theta0 = czt_eem_oem.form_initial_values(form, u, ys, omega, tau_grid, 1.0 / weights)
    after = czt_eem_oem.form_oem(form, u, ys, omega, theta0, weights, 0.3, 60)

    def fun(theta):
        r, _ = czt_eem_oem._weighted(form, theta, omega, u, ys, weights)
        return czt_eem_oem._stack(r)

    def jac(theta):
        _, j = czt_eem_oem._weighted(form, theta, omega, u, ys, weights)
        return -czt_eem_oem._stack(j)

    lower, upper = form.bounds(0.3)
    upper = np.maximum(upper, lower + 1e-12)
    before = scipy.optimize.least_squares(fun, np.clip(theta0, lower, upper), jac=jac,
                                          bounds=(lower, upper), method="trf", x_scale="jac",
                                          xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=1200)
    np.testing.assert_array_equal(after[0], before.x)
    assert after[1] == before.nfev
