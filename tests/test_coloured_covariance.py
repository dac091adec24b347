"""Coloured-noise covariance (bench.identify.covariance): against a Monte Carlo of the linear
estimator with known noise spectra, equal to the white form on white noise, and in identify."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from bench import loes
from bench.cli import main
from bench.identify import covariance as colcov
from bench.identify import czt_eem_oem, time_oe
from bench.identify.base import Settings, czt_transform, record_transforms, uniform_grid
from bench.inputs import make_input
from bench.record import Record
from tests.conftest import ROOT, sidpac_csv

DT, N = 1.0 / 32.0, 960                       # 30 s at 32 samples/s
OMEGA = uniform_grid((0.1, 10.0), 200)
THETA = np.array([0.4, 0.1, 0.9, 2.0, 0.1])  # a LOES, omega 1.41 rad/s


def _stack(z):
    return np.concatenate([z.real, z.imag], axis=0)


def _problem():
    """Sensitivities of a LOES fit to a 3-2-1-1 record on the zoom grid, and the kernel factor."""
    t = np.arange(N) * DT
    u = czt_transform(make_input("3211", t, pulse_s=1.1), DT, OMEGA)
    _, dg = loes.sensitivities(THETA, OMEGA)
    return _stack(dg * u[:, None]), czt_eem_oem.noise_kernel_factor(N, DT, OMEGA)


def _gauss_markov(rng, correlation_s, size):
    """Stationary first-order Gauss-Markov noise of unit variance (started in its stationary
    distribution)."""
    phi = np.exp(-DT / correlation_s)
    x = scipy.signal.lfilter([np.sqrt(1 - phi**2)], [1.0, -phi], rng.standard_normal(size),
                             zi=[phi * rng.standard_normal()])[0]
    return x


def _monte_carlo(noise, runs, seed):
    """Scatter of the linear (Gauss-Newton) estimator ``A^-1 J^T r`` of ``runs`` noise records
    against the mean reported standard errors, white and coloured."""
    jac, factor = _problem()
    rng = np.random.default_rng(seed)
    a_inv = np.linalg.inv(jac.T @ jac)
    steps, std_w, std_c = [], [], []
    for _ in range(runs):
        r = _stack(czt_transform(noise(rng), DT, OMEGA))
        steps.append(a_inv @ (jac.T @ r))
        out = colcov.covariances(jac, r, factor, OMEGA, N * DT)
        std_w.append(np.sqrt(np.diag(out["cov_white"])))
        std_c.append(np.sqrt(np.diag(out["cov_coloured"])))
    scatter = np.std(steps, axis=0, ddof=1)
    return scatter / np.mean(std_w, axis=0), scatter / np.mean(std_c, axis=0)


def test_coloured_bound_matches_monte_carlo_of_gauss_markov_noise():
    # 0.5 s correlation: the spectrum falls by 26x over the band, its corner (2 rad/s) near the
    # LOES's omega; 400 records (seed 11): the Monte Carlo std itself is good to ~3.5 % (1 sigma)
    white, coloured = _monte_carlo(lambda rng: _gauss_markov(rng, 0.5, N), 400, 11)
    assert np.all((coloured > 0.88) & (coloured < 1.12)), coloured
    # the white-noise bound does not hold here: the check above can tell the two apart
    assert np.max(white) > 1.4, white


def test_coloured_bound_on_white_noise_equals_white_bound():
    white, coloured = _monte_carlo(lambda rng: rng.standard_normal(N), 300, 12)
    assert np.all((white > 0.9) & (white < 1.1)), white
    assert np.all((coloured > 0.9) & (coloured < 1.1)), coloured
    # record by record, the local estimate averages back to the white one (seed 13)
    jac, factor = _problem()
    r = _stack(czt_transform(np.random.default_rng(13).standard_normal(N), DT, OMEGA))
    out = colcov.covariances(jac, r, factor, OMEGA, N * DT)
    ratio = np.sqrt(np.diag(out["cov_coloured"]) / np.diag(out["cov_white"]))
    assert np.all(np.abs(ratio - 1) < 0.15), ratio


def test_local_variance_degrees_of_freedom_sum_to_the_white_ones():
    jac, factor = _problem()
    r = _stack(czt_transform(np.random.default_rng(5).standard_normal(N), DT, OMEGA))
    # a window wider than the band is the whole band: the white estimate at every point
    out = colcov.covariances(jac, r, factor, OMEGA, N * DT, half_width_bins=1e3)
    np.testing.assert_allclose(out["var_local"], out["var_white"], rtol=1e-12)
    np.testing.assert_allclose(out["cov_coloured"], out["cov_white"], rtol=1e-9)


def _noisy_loes_record(correlation_s=None, seed=3, level=0.1):
    t = np.arange(N) * DT
    u = make_input("3211", t, pulse_s=1.1)
    from bench.plants import tf

    plant = tf.build({"kind": "tf", "num": list(THETA[:2]), "den": [1.0, *THETA[2:4]],
                      "delay_s": float(THETA[4])})
    y = plant.simulate(t, u).outputs
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(N) if correlation_s is None else _gauss_markov(rng, correlation_s, N)
    return Record(t, u, y + level * np.std(y) * e, "zoh")


def test_czt_white_figure_is_the_white_sandwich():
    rec = _noisy_loes_record()
    est = czt_eem_oem.identify(rec)
    omega = uniform_grid((0.1, 10.0), 200)
    u, y = record_transforms(rec, omega)
    _, jac, resid, *_ = czt_eem_oem.oem(u, y, omega, czt_eem_oem.initial_values(
        u, y, omega, np.arange(0, 0.3001, 0.0025), None, (0.1, 10.0)), tau_max_s=0.3)
    # record_s: the white figure clears the end transients' leakage too (issue 22)
    cov, _ = czt_eem_oem.covariance(jac, resid, czt_eem_oem.noise_kernel(N, DT, omega), DT,
                                    omega, u, record_s=N * DT)
    white = est.extra["std_error_white"]
    assert white["tau_s"] == pytest.approx(np.sqrt(cov[4, 4]), rel=1e-8)
    assert set(white) == set(est.std_error) == set(est.extra["std_error_coloured"])
    assert est.extra["covariance"] == "coloured (residual spectrum)"
    assert est.std_error == est.extra["std_error_coloured"]


@pytest.mark.parametrize("ident", [czt_eem_oem, time_oe])
def test_covariance_setting_chooses_std_error(ident):
    rec = _noisy_loes_record(correlation_s=0.5)
    white = ident.identify(rec, Settings(options={"covariance": "white"}))
    coloured = ident.identify(rec)
    assert white.extra["covariance"] == "white"
    assert white.std_error == white.extra["std_error_white"]
    assert coloured.std_error == coloured.extra["std_error_coloured"]
    np.testing.assert_array_equal(white.theta, coloured.theta)
    # a visibly coloured residual (0.5 s): the coloured bound of omega is the larger
    assert coloured.std_error["omega_rad_s"] > 1.2 * white.std_error["omega_rad_s"]


def test_identify_prints_both_and_refuses_a_bad_choice(capsys, tmp_path):
    args = ["identify", str(sidpac_csv()), "--time", "time_s", "--input", "stick",
            "--output", "q_measured", "--band", "0.126", "6.28", "--points", "50"]
    assert main(args + ["--json", "-", "--covariance", "white"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["covariance"] == "white" and doc["std_error"] == doc["std_error_white"]
    assert main(args + ["--report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "standard errors: coloured (residual spectrum)" in out and "(white " in out
    md = (tmp_path / "identify.md").read_text()
    assert "Standard errors: coloured (residual spectrum)" in md
    assert "| 95 % interval | white standard error |" in md
    assert main(args + ["--covariance", "pink"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["loes-bench identify: --covariance: must be one of coloured, white, "
                   "got 'pink'"]


def test_scenario_covariance_key_is_validated(tmp_path, capsys):
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text().replace(
        'method = "czt-eem-oem"', 'method = "czt-eem-oem"\ncovariance = "pink"')
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('"../models/', f'"{ROOT / "models"}/'))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "covariance" in err[0] and "pink" in err[0], err
