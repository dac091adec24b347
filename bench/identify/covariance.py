"""Parameter covariance of a frequency-domain fit under white or coloured output noise.

For a fit of transforms on a grid (``czt-eem-oem``), stacked real ``[Re; Im]``: ``J`` the
sensitivities, ``r`` the residual, ``K = W W^T`` the covariance of the transforms of unit white
noise at the grid points (Dirichlet kernels, ``czt_eem_oem.noise_kernel``), ``N`` further
directions the residual is cleared of (a smooth plant-LOES mismatch). ``H`` is the hat matrix of
``[J | N]`` and ``e = (I - H) r``.

- **white**: ``cov = A^-1 J^T K J A^-1 s^2``, ``A = J^T J``, ``s^2 = |e|^2 / (tr K - tr(H K))``
  (exact degrees of freedom for white noise).
- **coloured** (residual spectrum): for noise of a spectrum ``Phi`` that varies slowly over a
  DFT bin ``2 pi / T`` the transforms at the grid points have covariance ``D K D``,
  ``D = diag(s(w))``, ``s(w)^2`` the white-noise variance of the same spectral level
  (Pintelon & Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed., ch. 6:
  the DFT of filtered noise is the filter times the DFT of white noise plus an O(1/N)
  leakage term). ``s(w)^2`` is estimated from the residual by a Daniell window (Ljung,
  *System Identification*, 2nd ed., sec. 6.4) over ``+- half_width_bins`` DFT bins, with the
  degrees of freedom of each window counted exactly as in the white case (the local
  noise-variance estimate of Pintelon & Schoukens ch. 7, nonparametric noise models):
  ``s(w)^2 = sum_win |e_i|^2 / sum_win [(I - H) K (I - H)]_ii``. Summed over the whole band that
  ratio is the white estimate, so on white noise both agree up to the window's scatter. Then
  ``cov = A^-1 J^T D K D J A^-1``.
- The residual of a LOES fit holds, besides the noise, the deterministic difference between
  the plant and its LOES (``Delta G U``) and, on a record not at rest, the leakage of its end
  transients; neither scatters from run to run, so neither is noise. ``czt-eem-oem`` passes
  both as ``nuisance`` directions (global Chebyshev series in log w:
  ``czt_eem_oem._nuisance``).
- **noise spectrum of a record** (:func:`noise_spectrum`, for a fit on the record's samples,
  ``time-oe``, and on its DFT bins, ``fft-ls``): the mismatch and the transients are removed
  before the spectrum is estimated by the local polynomial method
  (Pintelon, Schoukens, Vandersteen & Barbe, *Estimation of nonparametric noise and FRF models
  for multivariable systems, part I*, Mech. Syst. Signal Process. 24, 2010; Pintelon &
  Schoukens 2nd ed. ch. 7, nonparametric noise models): on the record's own DFT bins
  ``Y_k = G(w_k) U_k + T(w_k) + V_k`` exactly for a linear plant, ``T`` the transient (the
  record's end values: smooth in ``w_k`` on the DFT bins, where ``exp(-j w_k T) = 1``); over
  ``2 n + 1`` neighbouring bins ``G`` and ``T`` are fitted as polynomials of degree 2 in the bin
  offset (whatever the plant and whatever its LOES, so the mismatch and the leakage go with
  them), and the centre bin's residual over ``1 - h_kk`` (its hat-matrix diagonal) is an
  unbiased estimate of ``E |V_k|^2``; these are averaged over the same ``+- half_width_bins``
  Daniell window as the residual estimate above. The spectrum is the record's, independent of
  the LOES fitted, and is what the sandwich needs: the output error's scatter is
  ``A^-1 S^T Sigma_v S A^-1`` for the noise ``v`` alone (Ljung, *System Identification*, 2nd
  ed., sec. 9.4, the asymptotic covariance of an output-error fit under coloured noise; Morelli
  & Klein, *Aircraft System Identification*, 2nd ed., 5.5, colored residuals, whose SIDPAC
  ``colores`` takes the residual itself for the noise).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from bench import loes
from bench.checks import Param

__all__ = ["COVARIANCE", "CHOICES", "HALF_WIDTH_BINS", "LPM_HALF_WIDTH", "LPM_DEGREE", "PARAM",
           "NoiseSpectrum", "choice", "label", "covariances", "local_variance", "named_std",
           "noise_spectrum"]

CHOICES = ("coloured", "white")
COVARIANCE = "coloured"
"""The one documented default: ``std_theta`` (``std_error``) is the coloured-noise bound."""
HALF_WIDTH_BINS = 2.0
"""Daniell window half width in DFT bins ``2 pi / T``: about 10 real degrees of freedom per local
estimate, a spectrum taken as constant over 4 bins (a first-order Gauss-Markov spectrum of
correlation time ``T_c`` changes by ``~ 4 pi T_c / T`` in log over it at its corner)."""

LPM_DEGREE = 2
"""Degree of the local polynomials of ``G`` and ``T`` (Pintelon et al. 2010 take 2)."""
LPM_HALF_WIDTH = 4
"""``n``: each local fit spans ``2 n + 1 = 9`` bins, 6 complex parameters, 3 complex degrees of
freedom left; the noise itself is then averaged over :data:`HALF_WIDTH_BINS` as before."""

PARAM = Param("covariance", str, COVARIANCE, "standard errors from the residual's spectrum "
              "(coloured) or for white output noise (white); both are reported",
              choices=CHOICES)

_LABELS = {"coloured": "coloured (residual spectrum)", "white": "white"}


def choice(settings) -> str:
    """The ``covariance`` setting of ``settings`` (default :data:`COVARIANCE`)."""
    return getattr(settings, "covariance", COVARIANCE) if settings is not None else COVARIANCE


def label(kind: str) -> str:
    """The ``extra["covariance"]`` text of a choice."""
    return _LABELS[kind]


def named_std(theta, cov) -> dict[str, float]:
    """Standard errors by name (``std_error``'s keys): the five parameters and the derived
    quantities (:func:`bench.loes.derived_std`)."""
    std = np.sqrt(np.clip(np.diag(cov)[:5], 0.0, None))
    out = dict(zip(loes.PARAMS, (float(x) for x in std), strict=True))
    out.update(loes.derived_std(theta[:5], cov[:5, :5]))
    return out


def _orthonormal(directions):
    """Orthonormal basis of the columns and the triangular factor (Householder QR, LAPACK
    dgeqrf / dorgqr without scipy's per-call checks)."""
    qr, tau, *_ = scipy.linalg.lapack.dgeqrf(np.asfortranarray(directions))
    r_fac = np.triu(qr[: qr.shape[1]])
    q = scipy.linalg.lapack.dorgqr(qr, tau)[0]
    return q, r_fac


def _kernel_product(x, factor, kernel):
    """``x^T K x`` through the factor ``W`` or ``K`` itself."""
    if kernel is None:
        wx = factor.T @ x
        return wx.T @ wx
    return x.T @ (kernel @ x)


def local_variance(e, rows, omega_rad_s, record_s, half_width_bins=HALF_WIDTH_BINS):
    """``s(w)^2 dt^2`` at each grid point (module docstring) from the cleared residual ``e``
    (``2m``) and the diagonal ``rows`` of ``(I - H) K (I - H)`` (``2m``), or ``(I - H) W``
    (``2m x rank``) whose rows' squared norms it is; NaN where a window holds no degrees of
    freedom."""
    m = len(omega_rad_s)
    num = e[:m] ** 2 + e[m:] ** 2
    if np.ndim(rows) == 2:
        rows = np.einsum("ij,ij->i", rows, rows)
    den = rows[:m] + rows[m:]
    half = half_width_bins * 2.0 * np.pi / record_s
    # boxcar over the grid points within +- half: cumulative sums between sorted bounds
    lo = np.searchsorted(omega_rad_s, omega_rad_s - half * (1 + 1e-12), side="left")
    hi = np.searchsorted(omega_rad_s, omega_rad_s + half * (1 + 1e-12), side="right")
    cn = np.concatenate([[0.0], np.cumsum(num)])
    cd = np.concatenate([[0.0], np.cumsum(den)])
    num_s, den_s = cn[hi] - cn[lo], cd[hi] - cd[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den_s > 0, num_s / den_s, np.nan)


def covariances(jac, resid, factor, omega_rad_s, record_s, nuisance=None,
                half_width_bins=HALF_WIDTH_BINS, kernel=None):
    """White and coloured covariances of a grid fit (module docstring).

    Parameters
    ----------
    jac, resid : ndarray
        Stacked real sensitivities (``2m x p``) and residual (``2m``), ``[Re; Im]`` of the grid.
    factor : ndarray
        ``W`` (``2m x rank``) with ``W W^T = K``, white noise of unit variance, transforms / dt.
    omega_rad_s : ndarray
        The grid (ascending).
    record_s : float
        Record length ``T`` (the DFT bin is ``2 pi / T``).
    nuisance : ndarray, optional
        Further directions (``2m x q``) the residual is cleared of.
    kernel : ndarray, optional
        ``K`` itself (``2m x 2m``) in place of ``factor`` (None then): the same figures to
        rounding, every product with ``K`` taken directly, without factoring it (a streaming
        fit, whose ``K`` changes with every update).

    Returns
    -------
    dict with ``cov_white``, ``cov_coloured`` (``p x p``, in ``theta``'s units),
    ``var_white`` (``s^2 dt^2``), ``var_local`` (``s(w)^2 dt^2`` per grid point) and ``dof``
    (``tr K - tr(H K)``).
    """
    p = jac.shape[1]
    directions = jac if nuisance is None else np.concatenate([jac, nuisance], axis=1)
    q, r_fac = _orthonormal(directions)
    # (J^T J)^-1 from the QR of J alone (the first p columns of the factorisation)
    r11_inv = scipy.linalg.lapack.dtrtri(np.triu(r_fac[:p, :p]))[0]
    r11_inv = np.triu(r11_inv)
    a_inv = r11_inv @ r11_inv.T
    e = resid - q @ (q.T @ resid)
    if kernel is None:
        w_perp = factor - q @ (q.T @ factor)
        dof = float(np.vdot(w_perp, w_perp))           # tr((I-H) K (I-H)) = tr K - tr(H K)
        rows = np.einsum("ij,ij->i", w_perp, w_perp)   # diag((I-H) K (I-H))
    else:
        kq = kernel @ q
        dof = float(np.trace(kernel) - np.vdot(q, kq))
        rows = kernel.diagonal() - 2.0 * np.einsum("ij,ij->i", q, kq) + np.einsum(
            "ij,ij->i", q @ (q.T @ kq), q)
    var_white = float(e @ e) / dof if dof > 0 else float("nan")
    var_local = local_variance(e, rows, omega_rad_s, record_s, half_width_bins)
    cov_white = var_white * (a_inv @ _kernel_product(jac, factor, kernel) @ a_inv)
    d = np.sqrt(np.concatenate([var_local, var_local]))
    cov_coloured = a_inv @ _kernel_product(d[:, None] * jac, factor, kernel) @ a_inv
    return {"cov_white": cov_white, "cov_coloured": cov_coloured, "var_white": var_white,
            "var_local": var_local, "dof": dof}


class NoiseSpectrum(NamedTuple):
    """Output-noise spectrum of a record on its DFT bins (:func:`noise_spectrum`)."""

    omega_rad_s: np.ndarray
    """The DFT bins ``2 pi k / (N dt)``, ``k = 1 .. N/2 - 1``."""
    phi: np.ndarray
    """Noise variance per sample at each bin: ``E |V_k|^2 / N`` (``sigma^2`` for white noise of
    std ``sigma``)."""

    def at(self, omega_rad_s) -> np.ndarray:
        """The spectrum interpolated linearly to ``omega_rad_s`` (held beyond the bins)."""
        return np.interp(omega_rad_s, self.omega_rad_s, self.phi)


def noise_spectrum(inputs, outputs, dt, response=None, max_omega_rad_s=None,
                   half_width=LPM_HALF_WIDTH, degree=LPM_DEGREE,
                   smooth_bins=HALF_WIDTH_BINS) -> NoiseSpectrum | None:
    """The output noise's spectrum of a record, its response to the input and its transients
    removed by the local polynomial method (module docstring); None where the record holds
    fewer DFT bins than one local fit.

    Parameters
    ----------
    inputs, outputs : ndarray
        The record's input and output samples (uniform, ``N`` each).
    dt : float
        Sample interval (s).
    response : callable, optional
        ``response(omega_rad_s)``: the fitted model's response from the input's samples to the
        output (a LOES with the input's hold), subtracted before the local fits so that these
        carry only the model's mismatch, not the whole response (module docstring).
    max_omega_rad_s : float, optional
        The highest frequency needed: bins beyond it (and beyond the windows reaching it) are
        left out.
    half_width, degree : int
        ``n`` and the polynomials' degree of the local fits.
    smooth_bins : float
        Half width (bins) of the Daniell window over the local estimates.
    """
    u = np.fft.rfft(np.asarray(inputs, dtype=float))
    y = np.fft.rfft(np.asarray(outputs, dtype=float))
    n_samples = len(outputs)
    bins = np.arange(1, (n_samples - 1) // 2 + 1)       # neither DC nor Nyquist
    omega = 2.0 * np.pi * np.arange(len(y)) / (n_samples * dt)
    if max_omega_rad_s is not None:
        reach = int(np.ceil(max_omega_rad_s / omega[1])) + 2 * half_width + int(smooth_bins) + 1
        bins = bins[:reach]
    if response is not None:
        y = y.copy()
        y[bins] -= response(omega[bins]) * u[bins]
    width = 2 * half_width + 1
    if len(bins) < width:
        return None
    # window of every bin: centred, shifted inward at the ends of the bins
    first = np.clip(bins - half_width, bins[0], bins[-1] - width + 1)
    idx = first[:, None] + np.arange(width)[None, :]
    offset = (idx - bins[:, None]).astype(float)
    powers = offset[..., None] ** np.arange(degree + 1)          # (bins, width, R + 1)
    x = np.concatenate([u[idx][..., None] * powers, powers.astype(complex)], axis=2)
    q, _ = np.linalg.qr(x)                                       # orthonormal local columns
    y_win = y[idx]
    resid = y_win - np.einsum("bwi,bi->bw", q, np.einsum("bwi,bw->bi", q.conj(), y_win))
    centre = bins - first
    rows = np.arange(len(bins))
    num = np.abs(resid[rows, centre]) ** 2
    den = 1.0 - np.sum(np.abs(q[rows, centre]) ** 2, axis=1)     # 1 - h_kk
    # Daniell window over +- smooth_bins bins: sum of |e|^2 over sum of their expectations
    k = int(np.floor(smooth_bins + 1e-9))
    kernel = np.ones(2 * k + 1)
    num_s = np.convolve(num, kernel, mode="same")
    den_s = np.convolve(den, kernel, mode="same")
    phi = num_s / np.maximum(den_s, 1e-300) / n_samples
    return NoiseSpectrum(omega[bins], phi)
