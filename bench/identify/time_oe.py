"""Time-domain output error: the LOES simulated on the record's samples and fitted to the output.

Morelli & Klein, *Aircraft System Identification*, 2nd ed., ch. 6 (output-error method), as in
NASA SIDPAC's ``oe``:

1. **Start**: the equation-error step of ``czt-eem-oem`` on the band
   (:func:`bench.identify.czt_eem_oem.initial_values`: Chirp-Z transforms, delay scan,
   Steiglitz-McBride iterations).
2. **Model**: the LOES output ``y(t_k)`` at the record's samples, simulated exactly: the state
   equations of ``(b1 s + b0) / (s^2 + a1 s + a0)`` driven by the delayed input are discretised
   with the matrix exponential over each sample interval split at the fractional delay
   (``tau_s = m dt + e``, ``0 <= e < dt``), so the delay is never rounded to the sample grid.
   The input between samples is the record's: held (``hold = "zoh"``, zero before the record, as
   :class:`bench.plants.tf.TfPlant` simulates) or, for samples of a continuous signal
   (``hold = "none"``), interpolated linearly between samples and equal to the first sample
   before the record (the delay line starts full, as SIDPAC's example record was simulated).
   The system starts at rest.
3. **Sensitivities** ``dy/dtheta`` are exact, from the same discretisation of the sensitivity
   equations: with ``w = v / D`` (``v`` the delayed input, ``D = s^2 + a1 s + a0``) and
   ``z = w / D``: ``dy/db1 = w'``, ``dy/db0 = w``, ``dy/da1 = -(b1 z'' + b0 z')``,
   ``dy/da0 = -(b1 z' + b0 z)``, ``dy/dtau = -dy/dt``.
4. **Fit**: Gauss-Newton with Levenberg-Marquardt damping (``scipy.optimize.least_squares``,
   trust-region reflective) of ``sum_k (y_k - y(t_k))^2`` within the bounds of
   :mod:`bench.loes` (``bench.loes.bounds``: delay in ``[0, tau_max_s]``, a1 >= 0, a0 > 0).
5. **Record not at rest** (``end_terms`` "on", or "auto" by
   :func:`~bench.identify.czt_eem_oem.needs_end_terms`): the free response of the initial state,
   ``(p1 s + p0) / (s^2 + a1 s + a0)`` (undelayed), and an output bias ``c`` are fitted as well;
   the start then uses ``czt-eem-oem``'s end terms, on the output less its last half second's
   mean (a guess of ``c``, which the equation error does not model).

Standard errors (Morelli & Klein ch. 6, the Cramer-Rao bounds of output error, and the section on
colored residuals; SIDPAC ``colores``), both in ``extra``:

- white: ``s^2 (S^T S)^-1``, ``s^2 = r^T r / (N - p)``, ``S`` the sensitivities, ``r`` the
  residual;
- coloured: ``(S^T S)^-1 [sum_i sum_j S_i R_vv(i - j) S_j^T] (S^T S)^-1`` with ``R_vv`` the
  noise's autocorrelation, evaluated in the frequency domain with the record's noise spectrum
  (:func:`bench.identify.covariance.noise_spectrum` of the residual: the local polynomial method,
  which removes the LOES mismatch and the transients before the spectrum is estimated; Ljung 9.4).
  SIDPAC's ``colores`` takes the residual's own autocorrelation at every lag for ``R_vv``, which
  counts the deterministic mismatch as noise (bars too large on a high-order plant); it remains
  the figure where the record has fewer DFT bins than one local fit.

The coloured one is reported as ``std_error`` (setting ``covariance = "white"``: the white one,
:mod:`bench.identify.covariance`): residuals of a LOES fitted to flight data are
seldom white (turbulence, the high-order plant's mismatch), and the white bound then states the
error bars too small.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from bench import loes
from bench.checks import Param
from bench.identify import covariance as colcov
from bench.identify.base import (
    Estimate,
    Settings,
    record_transforms,
    require_form,
    uniform_grid,
)
from bench.identify.czt_eem_oem import initial_values, needs_end_terms
from bench.record import Record

__all__ = ["NAME", "DESCRIPTION", "SETTINGS", "identify", "simulate", "covariances"]

NAME = "time-oe"
FORMS = ("q",)  # the pitch LOES of bench.loes only (bench.forms)
DESCRIPTION = "time-domain output error (Morelli & Klein), coloured-residual Cramer-Rao bounds"
SETTINGS = (
    Param("end_terms", str, "off", "fit the free response of the initial state and an output "
          "bias (on), assume a record starting at rest (off), or decide from the data (auto)",
          choices=("off", "on", "auto"), cli_default="auto"),
    Param("max_iter", int, 60, "iteration limit of the Levenberg-Marquardt fit", lo=1),
    colcov.PARAM,
)

_TAU_STEP_S = 0.0025   # the equation-error delay scan's step, as czt-eem-oem
_N_END = 3             # p1, p0 (free response of the initial state), c (output bias)


def _setting(settings, name):
    default = next(p.default for p in SETTINGS if p.name == name)
    return getattr(settings, name, default)


def _blocks(a1, a0):
    """State matrix of ``x = [w, w', z, z']`` (``w'' = v - a1 w' - a0 w``, ``z'' = w - a1 z'
    - a0 z``) and its input vector."""
    a = np.array([[0.0, 1.0, 0.0, 0.0], [-a0, -a1, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -a0, -a1]])
    return a, np.array([0.0, 1.0, 0.0, 0.0])


def _ramp_integrals(a, b, h):
    """``(exp(A h), int_0^h exp(A (h - s)) B ds, int_0^h exp(A (h - s)) B s ds)``."""
    n = a.shape[0]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n], big[:n, n], big[n, n + 1] = a, b, 1.0
    ex = scipy.linalg.expm(big * h)
    return ex[:n, :n], ex[:n, n], ex[:n, n + 1]


def _taps(a1, a0, dt, e, hold):
    """``Phi`` and the input taps ``T_j`` of ``x[k+1] = Phi x[k] + sum_j T_j u[k - m + j]``,
    ``j = -1, 0, 1``, for an input delayed by ``m dt + e`` (module docstring, step 2)."""
    a, b = _blocks(a1, a0)
    phi_e, g0_e, g1_e = _ramp_integrals(a, b, e)
    phi_r, g0_r, g1_r = _ramp_integrals(a, b, dt - e)
    phi = phi_r @ phi_e
    if hold == "zoh":  # u[k-m-1] over [t_k, t_k + e), u[k-m] over the rest
        return phi, (phi_r @ g0_e, g0_r, np.zeros(4))
    f = e / dt  # linear interpolation: the delayed input at t_k is f u[k-m-1] + (1-f) u[k-m]
    t_prev = phi_r @ (g0_e * f - g1_e / dt)
    t_now = phi_r @ (g0_e * (1.0 - f) + g1_e / dt) + g0_r - g1_r / dt
    return phi, (t_prev, t_now, g1_r / dt)


def _propagate(phi2, drive):
    """States of ``x[k+1] = Phi x[k] + drive[k]``, ``x[0] = 0``, for a 2x2 ``Phi``: the
    adjugate form ``(z^-1 I + z^-2 (Phi - tr(Phi) I)) / det(I - z^-1 Phi)`` by one IIR pass."""
    tr = phi2[0, 0] + phi2[1, 1]
    det = phi2[0, 0] * phi2[1, 1] - phi2[0, 1] * phi2[1, 0]
    f = scipy.signal.lfilter([0.0, 1.0], [1.0, -tr, det], drive, axis=0)
    g = np.zeros_like(f)
    g[1:] = f[:-1]
    return f + g @ (phi2 - tr * np.eye(2)).T


def _shifted(u_ext, pad, m, j, n):
    """``u[k - m + j]`` for ``k = 0..n-1`` from ``u_ext`` (``u`` preceded by ``pad`` samples)."""
    start = pad - m + j
    return u_ext[start: start + n]


def simulate(theta, time_s, inputs, hold="zoh", ends=None):
    """LOES output and its exact sensitivities on the record's samples (module docstring).

    Parameters
    ----------
    theta : array_like
        ``[b1, b0, a1, a0, tau_s]``.
    time_s, inputs : ndarray
        Uniform sample instants (s) and the input samples.
    hold : {"zoh", "none"}
        How the input runs between samples (:mod:`bench.record`).
    ends : array_like, optional
        ``[p1, p0, c]``: free response ``(p1 s + p0) / D`` of the initial state and output bias.

    Returns
    -------
    y : ndarray, shape (N,)
    sens : ndarray, shape (N, 5) or (N, 8) with ``ends``
        Columns ``dy/d[b1, b0, a1, a0, tau_s(, p1, p0, c)]``.
    """
    b1, b0, a1, a0, tau = (float(x) for x in theta[:5])
    u = np.asarray(inputs, dtype=float)
    n = len(u)
    dt = float(time_s[1] - time_s[0])
    if not tau >= 0.0:
        raise ValueError(f"tau_s must be >= 0, got {tau}")
    m, e = divmod(tau, dt)
    m = int(round(m))
    if abs(e - dt) <= 1e-12 * dt:  # divmod rounding: e is really 0
        m, e = m + 1, 0.0
    phi, taps = _taps(a1, a0, dt, e, hold)
    pad = m + 2
    before = 0.0 if hold == "zoh" else u[0]
    u_ext = np.concatenate([np.full(pad, before), u, [u[-1]]])
    seqs = [_shifted(u_ext, pad, m, j, n) for j in (-1, 0, 1)]
    drive = sum(np.outer(s, t) for s, t in zip(seqs, taps, strict=True))
    x = np.empty((n, 4))
    x[:, :2] = _propagate(phi[:2, :2], drive[:, :2])
    x[:, 2:] = _propagate(phi[2:, 2:], drive[:, 2:] + x[:, :2] @ phi[2:, :2].T)
    if hold == "zoh":
        v = seqs[0] if e > 0 else seqs[1]
    else:
        v = (e / dt) * seqs[0] + (1.0 - e / dt) * seqs[1]
    w, wd, z, zd = x.T
    wdd = v - a1 * wd - a0 * w
    zdd = w - a1 * zd - a0 * z
    y = b0 * w + b1 * wd
    sens = [wd, w, -(b1 * zdd + b0 * zd), -(b1 * zd + b0 * z), -(b0 * wd + b1 * wdd)]
    if ends is not None:
        p1, p0, c = (float(x) for x in ends)
        fw, fwd, fz, fzd = _free(phi, n).T      # impulse into w'' at t = 0
        y = y + p0 * fw + p1 * fwd + c
        fzdd = fw - a1 * fzd - a0 * fz
        sens[2] = sens[2] - (p1 * fzdd + p0 * fzd)
        sens[3] = sens[3] - (p1 * fzd + p0 * fz)
        sens += [fwd, fw, np.ones(n)]
    return y, np.column_stack(sens)


def _free(phi, n):
    """``Phi^k [0, 1, 0, 0]`` for ``k = 0..n-1``: the states after a unit impulse into ``w''``
    at ``t = 0`` (``w(0+) = 0``, ``w'(0+) = 1``)."""
    drive = np.zeros((n + 1, 4))
    drive[0, 1] = 1.0
    x = np.empty((n + 1, 4))
    x[:, :2] = _propagate(phi[:2, :2], drive[:, :2])
    x[:, 2:] = _propagate(phi[2:, 2:], x[:, :2] @ phi[2:, :2].T)
    return x[1:]


def covariances(sens, resid, inputs=None, dt=None):
    """White and coloured-residual covariances of an output-error fit (module docstring).

    With ``inputs`` and ``dt`` the noise spectrum is the record's
    (:func:`bench.identify.covariance.noise_spectrum` of the residual: the LOES mismatch and
    the transients removed); without them, or where the record is too short for it, the
    residual's own spectrum (``colores``). Returns ``(cov_white, cov_coloured)``.
    """
    n, p = sens.shape
    info_inv = np.linalg.pinv(sens.T @ sens)
    s2 = float(resid @ resid) / max(n - p, 1)
    white = s2 * info_inv
    # sum_i sum_j S_i R(i - j) S_j^T = sum_k R(k) sum_j S_{j+k} S_j^T, evaluated by FFT with
    # enough zero padding that no lag wraps
    size = 1 << int(np.ceil(np.log2(2 * n - 1)))
    spec = None if inputs is None else colcov.noise_spectrum(inputs, resid, dt)
    if spec is not None:
        spec_r = spec.at(2.0 * np.pi * np.fft.rfftfreq(size, dt))
    else:
        lag_sums = np.fft.irfft(np.abs(np.fft.rfft(resid, size)) ** 2, size)
        lags = np.arange(size)
        counts = n - np.minimum(lags, size - lags)   # N - |k| of the two-sided lags
        r_unbiased = np.where(counts > 0, lag_sums / np.maximum(counts, 1), 0.0)
        spec_r = np.fft.rfft(r_unbiased).real      # an even sequence: real spectrum
    spec_s = np.fft.rfft(sens, size, axis=0)
    weight = np.full(size // 2 + 1, 2.0)
    weight[0] = weight[-1] = 1.0
    middle = np.real((spec_s.conj() * (weight * spec_r)[:, None]).T @ spec_s) / size
    coloured = info_inv @ middle @ info_inv
    return white, coloured


_LOWER = np.concatenate([loes.LOWER, np.full(_N_END, -np.inf)])


def _fit(record, theta0, use_ends, max_iter, tau_max_s):
    """Output error from ``theta0`` within the bounds: ``loes.LOWER`` and the delay at most
    ``tau_max_s`` (``--tau-max``, as for czt-eem-oem)."""
    cache = {}

    def model(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            y, sens = simulate(x[:5], record.time_s, record.inputs, record.hold,
                               x[5:] if use_ends else None)
            cache[key] = (record.outputs - y, sens)
        return cache[key]

    lower = _LOWER[: len(theta0)]
    upper = np.concatenate([loes.bounds(tau_max_s)[1], np.full(_N_END, np.inf)])[: len(theta0)]
    upper = np.maximum(upper, lower + 1e-12)  # tau_max_s = 0: a delay held at 0
    start = np.clip(theta0, lower, upper)
    return scipy.optimize.least_squares(lambda x: model(x)[0], start,
                                        jac=lambda x: -model(x)[1], bounds=(lower, upper),
                                        method="trf", x_scale="jac", max_nfev=max_iter,
                                        ftol=1e-10, xtol=1e-10, gtol=1e-10)


def identify(record: Record, settings: Settings | None = None) -> Estimate:
    """Identify the LOES of ``record`` by time-domain output error (module docstring)."""
    settings = settings or Settings()
    require_form(record, settings, FORMS, NAME)
    end_terms = _setting(settings, "end_terms")
    use_ends = end_terms == "on" or (end_terms == "auto" and needs_end_terms(record))
    bias0 = float(np.mean(record.outputs[-max(2, round(0.5 / record.dt)):])) if use_ends else 0.0
    omega = uniform_grid(settings.band_rad_s, settings.points)
    u_tr, y_tr = record_transforms(Record(record.time_s, record.inputs,
                                          record.outputs - bias0, record.hold), omega)
    tau_grid = np.arange(0.0, settings.tau_max_s + _TAU_STEP_S / 2, _TAU_STEP_S)
    t_end = record.duration_s if use_ends else None
    eem = initial_values(u_tr, y_tr, omega, tau_grid, t_end, settings.band_rad_s)
    theta0 = np.concatenate([eem[:5], [0.0, 0.0, bias0]]) if use_ends else eem[:5]
    sol = _fit(record, theta0, use_ends, int(_setting(settings, "max_iter")),
               settings.tau_max_s)
    theta, resid, sens = sol.x, sol.fun, -sol.jac
    white, coloured = covariances(sens, resid, record.inputs, record.dt)
    converged = bool(sol.success)  # acceptance (stability, bounds) is the bench's
    reason = str(sol.message) if sol.success else f"not converged: {sol.message}"
    kind = colcov.choice(settings)
    cov = coloured if kind == "coloured" else white
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    extra = {
        "eem": dict(zip(loes.PARAMS, (float(x) for x in eem[:5]), strict=True)),
        "end_terms": bool(use_ends), "hold": record.hold,
        "std_error_kind": ("coloured-residual Cramer-Rao bound (Morelli & Klein; SIDPAC "
                           "colores)" if kind == "coloured" else "white-noise Cramer-Rao bound"),
        "covariance": colcov.label(kind),
        "std_error_white": colcov.named_std(theta, white),
        "std_error_coloured": colcov.named_std(theta, coloured),
        "residual_rms": float(np.sqrt(np.mean(resid**2))),
        "residual_lag1_autocorrelation": _lag1(resid),
        "samples": len(resid),
    }
    if use_ends:
        extra["initial_state_terms"] = {"p1": float(theta[5]), "p0": float(theta[6]),
                                         "output_bias": float(theta[7])}
    return Estimate(method=NAME, theta=theta[:5], std_theta=std[:5], cov=cov[:5, :5],
                    cost=0.5 * float(resid @ resid), iterations=int(sol.nfev),
                    converged=converged, reason=reason, band_rad_s=tuple(settings.band_rad_s),
                    extra=extra)


def _lag1(r):
    r = r - r.mean()
    den = float(r @ r)
    return float(r[1:] @ r[:-1] / den) if den > 0 else 0.0
