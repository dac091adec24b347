"""The traditional baseline (Table 2's "traditional" column): FFT frequency response + MIL-STD fit.

1. Frequency response as the spectral ratio ``H = Y / U`` of the plain FFT of the whole record, at
   the FFT's own frequencies ``2 pi k / T`` that fall inside the band (the input's hold undone, as
   for every identifier: it is a property of the record, not of the method).
2. Least-squares fit of gain (dB) and phase (deg) with the MIL-STD-1797A mismatch cost
   ``J = 20/n sum[(dG)^2 + 0.01745 (dphi)^2]`` (MIL-STD-1797A, appendix A, 4.2.1.2 discussion of
   equivalent systems; the seed paper's "least-squares based optimisation"), phase difference
   wrapped to (-180, 180], by ``scipy.optimize.least_squares`` (trust-region reflective), all
   five parameters free within the bench's common bounds (delay >= 0, a1 >= 0, a0 > 0).
3. ``converged`` says whether the optimiser stopped on its tolerance; whether the estimate
   counts is the bench's rule (``bench.score.acceptance``): from the fixed start the fit can
   run away to a pole far outside the band (zeta in the hundreds) where the cost no longer
   changes, and the bench refuses it (``pole_outside_band``), as it refuses an unstable one.
4. Fixed starting values, independent of the data's dynamics: ``zeta = 0.7``, ``omega`` = the
   geometric centre of the band, ``1/T_theta2 = omega / 2``, ``tau = 0``; the gain starts at the
   value that matches the mean measured dB level, since a start ten orders of magnitude off is no
   engineer's practice.

Standard errors: the gain and phase errors of a spectral ratio grow where the input has little
energy, so a single residual variance ``s^2 (S^T S)^-1`` misstates them. The bench reports the
first-order sandwich ``A^-1 J^T C J A^-1``, ``A = J^T J``, ``J`` the Jacobian of the weighted
dB and degree residuals and ``C`` their covariance from the record's output-noise spectrum
(:func:`bench.identify.covariance.noise_spectrum`, the local polynomial method on the same DFT
bins, the fitted LOES's response and the transients removed): ``H_k = Y_k / U_k`` errs by
``dH / H = V_k / Y_k``, so the dB and the phase error of bin ``k`` each have the variance
``E |V_k|^2 / (2 |Y_k|^2)`` times ``(20 / ln 10)^2`` and ``(180 / pi)^2``, independent between
bins and between the two (Bendat & Piersol, *Random Data*, 4th ed., ch. 9). The residuals
themselves hold the LOES's mismatch, which does not scatter from run to run, so the sandwich of
the residuals (each FFT frequency's dB and phase residuals as one cluster,
``A^-1 (sum_k J_k^T r_k r_k^T J_k) A^-1 n/(n-p)``) is in ``extra["std_error_cluster"]``
beside, and is the figure where the record holds too few bins for the noise spectrum.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from bench import loes
from bench.identify import covariance as colcov
from bench.identify.base import Estimate, Settings, hold_factor, require_form
from bench.record import Record

__all__ = ["identify", "starting_values", "fft_response"]

NAME = "fft-ls"
FORMS = ("q",)  # the pitch LOES of bench.loes only (bench.forms)
DESCRIPTION = "traditional: plain FFT ratio, MIL-STD-1797A gain/phase least squares"
SETTINGS = ()


def starting_values(omega_rad_s, h, band_rad_s):
    """The fixed start of step 4 (module docstring), gain matched in mean dB."""
    w0 = float(np.sqrt(band_rad_s[0] * band_rad_s[1]))
    return loes.gain_matched(loes.from_modal(0.7, w0, w0 / 2.0, 0.0), omega_rad_s, h)


def fft_response(record: Record, band_rad_s):
    """(omega, H) of the plain FFT spectral ratio inside the band."""
    n = len(record.inputs)
    dt = record.dt
    omega = 2 * np.pi * np.fft.rfftfreq(n, dt)
    inside = (omega >= band_rad_s[0]) & (omega <= band_rad_s[1])
    omega = omega[inside]
    u = np.fft.rfft(record.inputs)[inside] * hold_factor(omega, dt, record.hold)
    y = np.fft.rfft(record.outputs)[inside]
    with np.errstate(divide="ignore", invalid="ignore"):  # zeros of U are dropped by the caller
        return omega, y / u


def identify(record: Record, settings: Settings | None = None) -> Estimate:
    """Identify the LOES of ``record`` by the traditional method (module docstring)."""
    settings = settings or Settings()
    require_form(record, settings, FORMS, NAME)
    omega, h = fft_response(record, settings.band_rad_s)
    if len(omega) < 5:
        return _failed(settings, f"only {len(omega)} FFT points in the band; record too short")
    ok = np.isfinite(h) & (np.abs(h) > 0)
    omega, h = omega[ok], h[ok]
    theta0 = starting_values(omega, h, settings.band_rad_s)
    try:
        sol = _bounded_fit(theta0, omega, h)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return _failed(settings, f"least squares failed: {exc}")
    theta = sol.x
    p = len(theta)
    cluster = _cluster_sandwich(sol.jac, sol.fun, len(omega), p)
    cov = _noise_sandwich(record, theta, sol.jac, omega, settings.band_rad_s)
    if cov is None:
        cov = cluster
    converged = bool(sol.success)  # acceptance (stable, poles in the band) is the bench's
    reason = sol.message if sol.success else f"not converged: {sol.message}"
    return Estimate(method=NAME, theta=theta, std_theta=np.sqrt(np.clip(np.diag(cov), 0, None)),
                    cov=cov, cost=float(sol.fun @ sol.fun), iterations=int(sol.nfev),
                    converged=converged, reason=str(reason),
                    band_rad_s=tuple(settings.band_rad_s),
                    extra={"grid": "fft", "grid_points": len(omega), "hold": record.hold,
                           "cost_definition": "MIL-STD-1797A J",
                           "std_error_cluster": colcov.named_std(theta, cluster)})


def _noise_sandwich(record, theta, jac, omega, band_rad_s):
    """First-order covariance from the record's noise spectrum (module docstring), or None
    where the record holds too few DFT bins for it."""
    dt = record.dt
    spec = colcov.noise_spectrum(record.inputs, record.outputs, dt,
                                 lambda w: loes.response(theta, w) * hold_factor(w, dt,
                                                                                 record.hold),
                                 band_rad_s[1])
    if spec is None:
        return None
    n = len(record.outputs)
    y = np.fft.rfft(record.outputs)[np.rint(omega * n * dt / (2 * np.pi)).astype(int)]
    rel_var = n * spec.at(omega) / (2.0 * np.abs(y) ** 2)     # of Re and Im of dH / H
    scale = loes._J_SCALE / len(omega)                        # the weights of the residuals
    var = scale * np.concatenate([(20.0 / np.log(10.0)) ** 2 * rel_var,
                                  loes.PHASE_WEIGHT * (180.0 / np.pi) ** 2 * rel_var])
    a_inv = np.linalg.pinv(jac.T @ jac)
    return a_inv @ (jac.T @ (var[:, None] * jac)) @ a_inv


def _cluster_sandwich(jac, resid, n_freq, p):
    """Heteroscedasticity- and cluster-robust covariance (module docstring)."""
    a_inv = np.linalg.pinv(jac.T @ jac)
    # rows k (dB) and n_freq + k (phase) belong to frequency k
    score = jac[:n_freq] * resid[:n_freq, None] + jac[n_freq:] * resid[n_freq:, None]
    meat = score.T @ score * n_freq / max(n_freq - p, 1)
    return a_inv @ meat @ a_inv


def _bounded_fit(theta0, omega, h):
    """Least squares within the bounds: Levenberg-Marquardt, and only where its answer leaves
    the bounds a trust-region reflective fit from the clipped answer (the same bounded optimum,
    at a fraction of the cost in the common case)."""
    sol = scipy.optimize.least_squares(loes.mil_std_residuals, theta0, args=(omega, h),
                                       method="lm", max_nfev=1200)
    if np.all(sol.x >= loes.LOWER) and np.all(np.isfinite(sol.x)):
        return sol
    start = np.clip(np.where(np.isfinite(sol.x), sol.x, theta0), loes.LOWER + 1e-9, loes.UPPER)
    return scipy.optimize.least_squares(loes.mil_std_residuals, start, args=(omega, h),
                                        bounds=(loes.LOWER, loes.UPPER), x_scale="jac",
                                        max_nfev=1200)


def _failed(settings, reason):
    nan5 = np.full(5, np.nan)
    return Estimate(method=NAME, theta=nan5, std_theta=nan5, cov=np.full((5, 5), np.nan),
                    cost=float("nan"), iterations=0, converged=False, reason=reason,
                    band_rad_s=tuple(settings.band_rad_s))
