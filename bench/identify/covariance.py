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
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from bench import loes
from bench.checks import Param

__all__ = ["COVARIANCE", "CHOICES", "HALF_WIDTH_BINS", "PARAM", "choice", "label", "covariances",
           "local_variance", "named_std"]

CHOICES = ("coloured", "white")
COVARIANCE = "coloured"
"""The one documented default: ``std_theta`` (``std_error``) is the coloured-noise bound."""
HALF_WIDTH_BINS = 2.0
"""Daniell window half width in DFT bins ``2 pi / T``: about 10 real degrees of freedom per local
estimate, a spectrum taken as constant over 4 bins (a first-order Gauss-Markov spectrum of
correlation time ``T_c`` changes by ``~ 4 pi T_c / T`` in log over it at its corner)."""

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
