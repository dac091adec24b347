"""CIFER-style identifier: the record's frequency response with its coherence, then the
coherence-weighted MIL-STD-1797A fit.

After Tischler & Remple, *Aircraft and Rotorcraft System Identification*, 2nd ed., ch. 7-9
(frequency response, coherence, random error, composite windows) and ch. 11 (transfer-function
fitting: the cost and its coherence weight), as NAVFIT/CIFER match a LOES.

1. **Frequency response** ``H = Gxy / Gxx`` and coherence ``gamma^2 = |Gxy|^2 / (Gxx Gyy)`` on
   ``fit_points`` log-spaced frequencies over the band, the input's hold undone
   (:func:`bench.identify.base.hold_factor`), from windows chosen by what the record holds:

   - **a record at rest at both ends** (``composite = "auto"`` and not
     :func:`~bench.identify.czt_eem_oem.needs_end_terms`, or ``"off"``): the manoeuvre is
     captured whole, so the whole record untapered is exact at every frequency (no leakage, no
     resolution limit), while a shorter or tapered window cuts into the transient and biases
     ``H``, by far more than the random error on a 3-2-1-1. It is one average; its noise power
     per DFT bin is the median over the band of the residual variance of local quadratic fits
     of ``Y_k`` on ``U_k`` over ``2 noise_bins + 1`` neighbouring bins (a local polynomial
     estimate after Pintelon et al., Mech. Syst. Signal Process. 24, 2010), taken as white,
     and ``gamma^2 = 1 - P / |Y|^2``;
   - **a record not at rest** (``"auto"``; ``"on"`` for any record): the composite of
     ``windows`` Hann-tapered window lengths from ``min_window_s`` to half the record, spaced
     geometrically, each averaging its segments overlapped by ``overlap`` (Welch); a window is
     used only at frequencies with two periods in it.

2. **Random error** of ``H`` (Bendat & Piersol, *Random Data*, 4th ed., ch. 9; Tischler &
   Remple ch. 7): ``eps_r = sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))``, the normalised standard
   error of ``|H|`` and the standard error of its phase (rad); ``n_d`` is Welch's (1967)
   equivalent number of independent averages of overlapped segments, ``K / (1 + 2 sum_j
   (1 - j / K) rho_j^2)`` with ``rho_j`` the taper's overlap correlation, 1 for the whole record.
3. **Composite**: each frequency from the window of least random error. Frequencies with
   ``gamma^2`` below ``coherence_min`` (0.6, Tischler & Remple ch. 11) or none are left out
   (``extra["dropped_rad_s"]``).
4. **Fit** of ``J = 20/n sum_i W_i [(dG_i)^2 + 0.01745 (dphi_i)^2]`` (gain dB, phase deg,
   MIL-STD-1797A Appendix A 4.2.1.2: :func:`bench.loes.mil_std_residuals`) with the coherence
   weight ``W_i = [1.58 (1 - exp(-gamma_i^2))]^2`` (Tischler & Remple ch. 11; the exponent is
   gamma^2). Levenberg-Marquardt with the analytic Jacobian, within the bounds of
   :mod:`bench.loes` (trust-region reflective where it would leave them), from the start of
   least cost among the equation error of ``czt-eem-oem`` on the response
   (:func:`bench.identify.czt_eem_oem.initial_values`) and a small grid of modal LOES.
5. **Converged** says whether the optimiser stopped on its tolerance; whether the estimate
   counts is the bench's rule (``bench.score.acceptance``): on a noisy 3-2-1-1 the MIL-STD
   cost can have its least value at a LOES with one pole far above the band, which the band's
   data do not determine; the bench refuses it (``pole_outside_band``, with the poles).

Standard errors: ``theta`` minimises ``r^T r``, ``r = D (d(theta) - d)``, ``d`` the measured
gains (dB) and phases (deg), ``D`` the cost's weights; to first order ``cov = (J^T J)^-1 J^T D
C D J (J^T J)^-1``, ``J = dr/dtheta``, ``C`` the covariance of ``d``: standard deviations
``(20 / ln 10) eps_r`` dB and ``(180 / pi) eps_r`` deg, and between frequencies the correlation
of their errors for white output noise (the errors of ``H`` are linear in the noise, through the
windows' Fourier kernels), which matters where log-spaced frequencies lie closer than the
record's resolution ``2 pi / T``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.optimize
import scipy.stats

from bench import loes
from bench.checks import Param
from bench.identify.base import Estimate, Settings, hold_factor, require_form
from bench.identify.czt_eem_oem import initial_values, needs_end_terms
from bench.record import Record

__all__ = ["NAME", "DESCRIPTION", "SETTINGS", "identify", "frequency_response", "fit_response",
           "log_frequencies", "random_error", "coherence_weight"]

NAME = "cifer-mil"
FORMS = ("q",)  # the pitch LOES of bench.loes only (bench.forms)
DESCRIPTION = "CIFER-style: frequency response with coherence, coherence-weighted MIL-STD fit"
SETTINGS = (
    Param("fit_points", int, 30, "log-spaced frequencies of the response and the fit",
          lo=20, hi=400),
    Param("coherence_min", float, 0.6, "frequencies of lower coherence gamma^2 are left out of "
          "the fit", lo=0.0, hi=1.0),
    Param("composite", str, "auto", "composite of overlapped tapered windows (on), the whole "
          "record (off), or the composite only for a record not at rest (auto)",
          choices=("auto", "on", "off")),
    Param("windows", int, 5, "window lengths of the composite", lo=1, hi=10),
    Param("overlap", float, 0.8, "overlap of the composite's segments, a fraction of the window",
          lo=0.0, hi=0.9),
    Param("min_window_s", float, 5.0, "shortest window of the composite", lo=0.5, unit="s"),
    Param("noise_bins", int, 3, "m: the whole record's noise from local fits over 2 m + 1 DFT "
          "bins", lo=2, hi=10),
)

_DB = 20.0 / np.log(10.0)
_DEG = 180.0 / np.pi
_TAU_STEP_S = 0.0025   # the equation-error delay scan's step, as czt-eem-oem


def _setting(settings, name):
    default = next(p.default for p in SETTINGS if p.name == name)
    return getattr(settings, name, default)


def log_frequencies(band_rad_s, points) -> np.ndarray:
    """``points`` log-spaced frequencies over ``band_rad_s`` (rad/s)."""
    return np.geomspace(band_rad_s[0], band_rad_s[1], points)


def random_error(coherence, n_d):
    """Normalised random error of ``|H|`` (and standard error of its phase, rad):
    ``sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))`` (Bendat & Piersol ch. 9)."""
    coherence = np.asarray(coherence, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(np.clip(1.0 - coherence, 0.0, None)) / np.sqrt(2.0 * n_d * coherence)


def coherence_weight(coherence):
    """Tischler & Remple's (ch. 11) weight of a frequency in the fit,
    ``W = [1.58 (1 - exp(-gamma^2))]^2`` (``coherence`` is gamma^2; 1 at gamma^2 = 1)."""
    return (1.58 * (1.0 - np.exp(-np.asarray(coherence, dtype=float)))) ** 2


@lru_cache(maxsize=64)
def _kernel(length, dt, omega_key, taper):
    """Fourier kernel ``w_n exp(-j omega n dt)``, shape ``(length, n_freq)``, and the taper."""
    omega = np.frombuffer(omega_key)
    w = np.hanning(length + 2)[1:-1] if taper else np.ones(length)
    k = w[:, None] * np.exp(-1j * np.outer(np.arange(length) * dt, omega))
    k.setflags(write=False)
    return k, w


def _welch_averages(w, step, count):
    """Welch's equivalent number of independent averages of ``count`` segments of taper ``w``
    started ``step`` samples apart."""
    energy = float(w @ w)
    total = 0.0
    for j in range(1, min(count, -(-len(w) // step))):
        rho = float(w[: len(w) - j * step] @ w[j * step:]) / energy
        total += (1.0 - j / count) * rho * rho
    return count / (1.0 + 2.0 * total)


def _noise_power(record, band_rad_s, m):
    """White noise power per DFT bin of the output (module docstring, step 1), or None when
    the band holds fewer than 3 bins with ``m`` neighbours on each side."""
    n = len(record.outputs)
    w = 2 * np.pi * np.fft.rfftfreq(n, record.dt)
    centres = np.flatnonzero((w >= band_rad_s[0]) & (w <= band_rad_s[1]))
    centres = centres[(centres >= m + 1) & (centres + m < len(w))]
    if len(centres) < 3:
        return None
    u = np.fft.rfft(record.inputs)
    u[1:] *= hold_factor(w[1:], record.dt, record.hold)
    y = np.fft.rfft(record.outputs)
    d = np.arange(-m, m + 1)
    idx = centres[:, None] + d[None, :]
    x = u[idx][..., None] * (d[:, None] ** np.arange(3))[None, :, :]   # (bins, 2m+1, 3)
    coef = np.linalg.solve(np.einsum("fbi,fbj->fij", x.conj(), x),
                           np.einsum("fbi,fb->fi", x.conj(), y[idx])[..., None])
    resid = y[idx] - (x @ coef)[..., 0]
    dof = 2 * (2 * m + 1 - 3)       # real degrees of freedom of each local fit
    local = np.sum(np.abs(resid) ** 2, axis=1) / (dof / 2)
    return float(np.median(local) / (scipy.stats.chi2.median(dof) / dof))


def _whole_record(record, omega, band_rad_s, m):
    """``H = Y / U`` of the untapered whole record, its coherence, and ``dH / H`` per output
    sample (``exp(-j omega t) / Y``)."""
    kern, _ = _kernel(len(record.outputs), record.dt, omega.tobytes(), False)
    u = (record.inputs @ kern) * hold_factor(omega, record.dt, record.hold)
    y = record.outputs @ kern
    noise = _noise_power(record, band_rad_s, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        coherence = (np.full(len(omega), np.nan) if noise is None
                     else np.clip(1.0 - noise / np.abs(y) ** 2, 0.0, 1.0))
        return y / u, coherence, kern.T / y[:, None]


class _Window:
    """Welch spectra of one tapered window length on the fit frequencies."""

    def __init__(self, record, omega, length, step):
        dt = record.dt
        kern, w = _kernel(length, dt, omega.tobytes(), True)
        self.starts = np.arange(0, len(record.outputs) - length + 1, step)
        view = np.lib.stride_tricks.sliding_window_view
        to_start = np.exp(-1j * np.outer(self.starts * dt, omega))   # common time origin
        self.u = (view(record.inputs, length)[self.starts] @ kern) * to_start * hold_factor(
            omega, dt, record.hold)
        self.y = (view(record.outputs, length)[self.starts] @ kern) * to_start
        self.kern, self.length, self.dt = kern, length, dt
        self.n_d = _welch_averages(w, step, len(self.starts))
        self.gxx = np.sum(np.abs(self.u) ** 2, axis=0)
        gyy = np.sum(np.abs(self.y) ** 2, axis=0)
        gxy = np.sum(self.u.conj() * self.y, axis=0)
        usable = omega >= 2.0 * 2 * np.pi / (length * dt)     # two periods in the window
        with np.errstate(divide="ignore", invalid="ignore"):
            self.h = gxy / self.gxx
            self.coherence = np.where(usable, np.abs(gxy) ** 2 / (self.gxx * gyy), np.nan)

    def noise_rows(self, idx, omega, n):
        """``dH_i / H_i`` per output sample for the frequencies ``idx``."""
        rows = np.zeros((len(idx), n), dtype=complex)
        scale = (self.u[:, idx].conj() / (self.gxx[idx] * self.h[idx])
                 * np.exp(-1j * np.outer(self.starts * self.dt, omega[idx])))
        for k, s in enumerate(self.starts):
            rows[:, s: s + self.length] += scale[k][:, None] * self.kern[:, idx].T
        return rows


def frequency_response(record: Record, band_rad_s, settings: Settings | None = None) -> dict:
    """The record's frequency response and its statistics (module docstring, steps 1-3).

    Returns a dict: ``omega`` (rad/s), ``h``, ``coherence``, ``random_error``, ``window_s``
    (the window each frequency came from), ``windows_s`` (every window), ``noise_rows``
    (``dH/H`` per output sample) and ``composite`` (whether tapered windows were used).
    """
    settings = settings or Settings()
    omega = log_frequencies(band_rad_s, int(_setting(settings, "fit_points")))
    n = len(record.outputs)
    mode = _setting(settings, "composite")
    composite = mode == "on" or (mode == "auto" and needs_end_terms(record))
    if not composite:
        h, coh, rows = _whole_record(record, omega, band_rad_s,
                                     int(_setting(settings, "noise_bins")))
        return {"omega": omega, "h": h, "coherence": coh, "random_error": random_error(coh, 1.0),
                "window_s": np.full(len(omega), n * record.dt), "windows_s": [n * record.dt],
                "noise_rows": rows, "composite": False}
    t_max = 0.5 * n * record.dt
    t_min = min(float(_setting(settings, "min_window_s")), t_max)
    count = int(_setting(settings, "windows"))
    overlap = float(_setting(settings, "overlap"))
    windows = []
    for t_win in np.geomspace(t_min, t_max, count) if count > 1 else [t_max]:
        length = int(round(t_win / record.dt))
        windows.append(_Window(record, omega, length, max(1, round(length * (1 - overlap)))))
    eps = np.array([random_error(w.coherence, w.n_d) for w in windows])
    pick = np.argmin(np.where(np.isfinite(eps), eps, np.inf), axis=0)
    cols = np.arange(len(omega))
    rows = np.zeros((len(omega), n), dtype=complex)
    for j, win in enumerate(windows):
        idx = np.flatnonzero(pick == j)
        if len(idx):
            rows[idx] = win.noise_rows(idx, omega, n)
    lengths = np.array([w.length for w in windows])
    return {"omega": omega, "h": np.array([w.h for w in windows])[pick, cols],
            "coherence": np.array([w.coherence for w in windows])[pick, cols],
            "random_error": eps[pick, cols], "window_s": lengths[pick] * record.dt,
            "windows_s": [float(x) * record.dt for x in lengths], "noise_rows": rows,
            "composite": True}


def _residuals_jac(theta, omega, h, sqrt_w):
    """Coherence-weighted MIL-STD-1797A residuals and their analytic Jacobian."""
    r = np.tile(sqrt_w, 2) * loes.mil_std_residuals(theta, omega, h)
    g, dg = loes.sensitivities(theta, omega)
    rel = dg / g[:, None]          # d ln G: real part per neper, imaginary part per radian
    scale = np.sqrt(20.0 / len(omega)) * sqrt_w[:, None]
    jac = np.concatenate([scale * _DB * rel.real,
                          scale * np.sqrt(loes.PHASE_WEIGHT) * _DEG * rel.imag])
    return r, jac


def _start(theta_eem, omega, h, sqrt_w, band_rad_s):
    """The start of least cost among the equation-error LOES and a modal grid (zeta 0.4, 0.8,
    1.4; four omega over the band; ``1/T_theta2 = omega / 2``; no delay; gain matched by
    :func:`bench.loes.gain_matched`): the equation error leans on the lowest frequencies, where
    the response of a short record is least like that of the aircraft."""
    lo, hi = band_rad_s
    starts = [np.clip(np.asarray(theta_eem, dtype=float), loes.LOWER, loes.UPPER)]
    starts += [loes.gain_matched(loes.from_modal(zeta, w, w / 2.0, 0.0), omega, h)
               for zeta in (0.4, 0.8, 1.4) for w in np.geomspace(2 * lo, hi / 2, 4)]
    cost = [float(np.sum(_residuals_jac(t, omega, h, sqrt_w)[0] ** 2))
            if np.all(np.isfinite(t)) else np.inf for t in starts]
    return starts[int(np.argmin(cost))]


def _fit(theta0, omega, h, sqrt_w, max_nfev):
    """Levenberg-Marquardt (MINPACK); where its answer leaves the bounds of :mod:`bench.loes`,
    trust-region reflective within them from the clipped answer."""
    cache = {}

    def both(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = _residuals_jac(x, omega, h, sqrt_w)
        return cache[key]

    def fun(x):
        return both(x)[0]

    def jac(x):
        return both(x)[1]

    sol = scipy.optimize.least_squares(fun, theta0, jac=jac, method="lm", max_nfev=max_nfev)
    if np.all(sol.x >= loes.LOWER) and np.all(np.isfinite(sol.x)):
        return sol
    start = np.clip(np.where(np.isfinite(sol.x), sol.x, theta0), loes.LOWER + 1e-9, loes.UPPER)
    return scipy.optimize.least_squares(fun, start, jac=jac, bounds=(loes.LOWER, loes.UPPER),
                                        method="trf", x_scale="jac", max_nfev=max_nfev)


def _covariance(jac, sqrt_w, eps, rows):
    """First-order covariance of the weighted fit (module docstring)."""
    ar, ai = rows.real, rows.imag
    cov_e = np.block([[ar @ ar.T, ar @ ai.T], [ai @ ar.T, ai @ ai.T]])
    sd = np.sqrt(np.diag(cov_e))
    sigma = np.concatenate([_DB * eps, _DEG * eps])
    c = cov_e / np.outer(sd, sd) * np.outer(sigma, sigma)
    weight = np.sqrt(20.0 / len(eps)) * np.concatenate(
        [sqrt_w, np.sqrt(loes.PHASE_WEIGHT) * sqrt_w])
    a_inv = np.linalg.pinv(jac.T @ jac)
    return a_inv @ (jac.T @ (weight[:, None] * c * weight[None, :]) @ jac) @ a_inv


def fit_response(omega, h, coherence, band_rad_s, tau_max_s=0.3, max_nfev=1200):
    """The coherence-weighted MIL-STD-1797A fit of a LOES to the response ``h`` at
    ``omega`` (module docstring, step 4). Returns ``(solution, theta_eem)``: the
    ``scipy.optimize.least_squares`` result (``x`` the LOES, ``jac`` the weighted residuals'
    Jacobian) and the equation-error start."""
    omega, h = np.asarray(omega, dtype=float), np.asarray(h, dtype=complex)
    sqrt_w = np.sqrt(coherence_weight(coherence))
    tau_grid = np.arange(0.0, tau_max_s + _TAU_STEP_S / 2, _TAU_STEP_S)
    theta_eem = initial_values(np.ones_like(h), h, omega, tau_grid, None, band_rad_s)[:5]
    return _fit(_start(theta_eem, omega, h, sqrt_w, band_rad_s), omega, h, sqrt_w,
                max_nfev), theta_eem


def identify(record: Record, settings: Settings | None = None) -> Estimate:
    """Identify the LOES of ``record`` CIFER-style (module docstring)."""
    settings = settings or Settings()
    require_form(record, settings, FORMS, NAME)
    resp = frequency_response(record, settings.band_rad_s, settings)
    c_min = float(_setting(settings, "coherence_min"))
    keep = (resp["coherence"] >= c_min) & np.isfinite(resp["h"]) & (np.abs(resp["h"]) > 0)
    coh = resp["coherence"][keep]
    extra = {"grid": "log", "grid_points": int(keep.sum()), "hold": record.hold,
             "cost_definition": "coherence-weighted MIL-STD-1797A J (Tischler & Remple ch. 11)",
             "coherence_min": c_min,
             "dropped_rad_s": [round(float(w), 4) for w in resp["omega"][~keep]],
             "composite": resp["composite"],
             "windows_s": [round(float(x), 3) for x in resp["windows_s"]],
             "window_of_point_s": [round(float(x), 3) for x in resp["window_s"][keep]]}
    if keep.sum() < 5:
        nan5 = np.full(5, np.nan)
        return Estimate(method=NAME, theta=nan5, std_theta=nan5, cov=np.full((5, 5), np.nan),
                        cost=float("nan"), iterations=0, converged=False,
                        reason=f"only {int(keep.sum())} frequencies with coherence >= {c_min}",
                        band_rad_s=tuple(settings.band_rad_s), extra=extra)
    sol, theta_eem = fit_response(resp["omega"][keep], resp["h"][keep], coh,
                                  settings.band_rad_s, settings.tau_max_s,
                                  20 * settings.max_iter)
    theta = sol.x
    cov = _covariance(sol.jac, np.sqrt(coherence_weight(coh)), resp["random_error"][keep],
                      resp["noise_rows"][keep])
    converged = bool(sol.success)  # acceptance (stable, poles in the band) is the bench's
    reason = str(sol.message) if sol.success else f"not converged: {sol.message}"
    extra["eem"] = dict(zip(loes.PARAMS, (float(x) for x in theta_eem), strict=True))
    extra["mean_coherence"] = float(np.mean(coh))
    return Estimate(method=NAME, theta=theta, std_theta=np.sqrt(np.clip(np.diag(cov), 0, None)),
                    cov=cov, cost=float(sol.fun @ sol.fun), iterations=int(sol.nfev),
                    converged=converged, reason=reason, band_rad_s=tuple(settings.band_rad_s),
                    extra=extra)
