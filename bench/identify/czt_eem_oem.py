"""The seed paper's identifier: Chirp-Z transform, equation error for initial values, output error.

1. Chirp-Z transform of input and output on a uniform grid over the band (eqs. 7-10), the input's
   hold undone (``bench.identify.base.hold_factor``).
2. Equation error (eqs. 12-15): for a fixed delay, ``Y = [e^{-tau s} U (b1 s + b0) - Y (a1 s + a0)]
   / s^2`` is linear in ``b1, b0, a1, a0``; solved by least squares for every delay of a scan over
   ``[0, tau_max_s]`` in steps of 2.5 ms; the delay with the smallest residual starts step 3.
3. Output error (eqs. 16-19): ``J = 1/2 (Y - G U)^H (Y - G U)`` minimised over all five parameters
   by Levenberg-Marquardt (Gauss-Newton eq. 19 with Marquardt damping) with analytic sensitivities
   ``S = dG/dtheta U``. The delay is bounded to ``[0, tau_max_s]`` (0: one policy for truth and
   identifiers alike; ``tau_max_s``: the user's bound, ``bench.loes.bounds``),
   and the denominator kept stable (``a1 >= 0``, ``a0 > 0``): a frequency-domain fit does not
   by itself know that an unstable rational function cannot be the LOES of a stable aircraft.
   The EEM delay scan likewise keeps only delays whose fit is stable.

Assumption about the record: the plant is at rest (zero perturbation state) at both ends, so the
finite Fourier transforms obey ``Y = G U``. Where it is not (``end_terms = "on"``), the transients
``(p1 s + p0 - e^{-s T} (q1 s + q0)) / (s^2 + a1 s + a0)`` of the initial and final states are
added to the model, linear in ``p1, p0, q1, q0``, in both the EEM and the OEM step.

Other LOES forms (``settings.form``, ``bench.forms``): the same three steps over all the form's
outputs jointly. The equation error ``D Y_k = N_k e^{-tau_k s} U`` is linear in the numerator and
shared denominator coefficients for fixed delays (``bench.forms.equation_error``): each output's
delay is scanned on its own equation, then all outputs are solved together and refined by
Steiglitz-McBride steps. The output error stacks every output's residual ``Y_k - G_k U``, each
weighted by the inverse of its own noise std estimated from its residual (output error with an
estimated noise covariance, Klein & Morelli 2006, Aircraft System Identification, 6.2: the
weights are updated from the residuals and the fit repeated), in the form's named parameters
within its bounds. The covariance is the sandwich below with the block-diagonal kernel of
independent white noise on every output. End terms are not modelled for these forms.

Standard errors hold for any grid density: for output noise white in time, whose Fourier
transforms at the grid points are correlated (``K``, Dirichlet kernels), the covariance is the
sandwich ``A^-1 S^T K S A^-1 sigma^2`` with ``A = S^T S`` and ``sigma^2`` estimated from the
residuals with the exact degrees of freedom ``tr K - tr(A^-1 S^T K S)``. ``std_theta`` is by
default the coloured-noise form ``A^-1 S^T D K D S A^-1`` with ``D`` the residual's smoothed
spectrum (:mod:`bench.identify.covariance`, setting ``covariance``); both are in ``extra``. Both
estimate the noise from the residual cleared of the LOES's directions, of a smooth mismatch
``U(w) Delta(w)`` and of the leakage of the record's end transients (:func:`_nuisance`): the two
deterministic parts of a residual, which do not scatter from run to run.
Other forms than ``q`` report the white-noise figure only (``extra["covariance"]`` says so).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.optimize

from bench import forms, loes
from bench.checks import Param
from bench.errors import IdentificationError
from bench.identify import covariance as colcov
from bench.identify.base import END_TERMS, Estimate, Settings, record_transforms, uniform_grid
from bench.record import Record

__all__ = ["identify", "fit_transforms", "finish", "eem", "initial_values", "oem", "covariance",
           "noise_kernel", "noise_kernel_factor", "needs_end_terms", "end_columns"]

NAME = "czt-eem-oem"
FORMS = forms.NAMES
DESCRIPTION = "the seed paper's: Chirp-Z transform, equation error, output error"
SETTINGS = (
    Param("end_terms", str, Settings.end_terms, "model the transients of a record not at rest "
          "at its ends (on), assume rest (off), or decide from the data (auto)",
          choices=END_TERMS, cli_default="auto"),
    Param("max_iter", int, Settings.max_iter, "iteration limit of the output-error step", lo=1),
    colcov.PARAM,
)
_TAU_STEP_S = 0.0025


def needs_end_terms(record: Record, fraction: float = 0.1) -> bool:
    """Whether a record is not at rest at its ends (for ``end_terms = "auto"``).

    The mean of the first and of the last half second of the output and of the input is compared
    with ``fraction`` of the signal's peak magnitude.
    """
    n = max(2, int(round(0.5 / record.dt)))
    for x in (record.outputs, record.inputs):
        peak = np.max(np.abs(x))
        if peak > 0 and max(abs(np.mean(x[:n])), abs(np.mean(x[-n:]))) > fraction * peak:
            return True
    return False


def end_columns(s, t_end_s):
    """Columns of the end terms ``p1 s + p0 - e^{-s T} (q1 s + q0)`` (before dividing by the
    LOES denominator), in the order ``[p1, p0, q1, q0]``."""
    late = np.exp(-s * t_end_s)
    return np.column_stack([s, np.ones_like(s), -late * s, -late])


def eem(u, y, omega_rad_s, tau_grid_s, t_end_s=None, prefilter=None):
    """Equation-error estimate (eq. 12, eq. 15) with a delay scan.

    The equation ``s^2 Y + (a1 s + a0) Y = (b1 s + b0) e^{-s tau} U`` is divided by
    ``prefilter(s)``: ``s^2`` is the paper's eq. 12 (the default); a previous estimate's
    denominator makes it a Steiglitz-McBride iteration. Returns ``(theta, tau_s, residual)``
    with ``theta = [b1, b0, a1, a0, tau_s, *end_terms]``.
    """
    return _DelayScan(u, y, omega_rad_s, tau_grid_s, t_end_s).fit(prefilter)


class _DelayScan:
    """The equation error of one record for every delay of a scan, for any prefilter ``P``.

    Every column of the equation (``U s, U`` times ``exp(-s tau)``; ``-Y s, -Y``, the end terms;
    the target ``s^2 Y``) is a column of the record over ``P``, so the normal equations of the
    real parameters are ``Re(Z^H |P|^-2 Z)``, ``Z`` the record's columns: for every delay the
    zero-delay Gram matrix with its input-by-rest block replaced, and that block, for all delays
    at once, one real product of the scan's cached ``[cos(w tau), -sin(w tau)]`` with the
    weighted column pairs. A prefilter changes only ``|P|^-2``.
    """

    _MOVING = 2  # the input columns U s, U: the only ones the delay multiplies

    def __init__(self, u, y, omega_rad_s, tau_grid_s, t_end_s=None):
        omega_rad_s = np.asarray(omega_rad_s, dtype=float)
        tau_grid_s = np.asarray(tau_grid_s, dtype=float)
        s = 1j * omega_rad_s
        cols = [u * s, u, -y * s, -y]
        if t_end_s is not None:
            cols.extend(end_columns(s, t_end_s).T)
        cols.append(y * s**2)
        z = np.column_stack(cols)
        pairs = (z[:, :self._MOVING].conj()[:, :, None]
                 * z[:, None, self._MOVING:]).reshape(len(s), -1)
        self.s, self.tau_grid_s = s, tau_grid_s
        self.p = z.shape[1] - 1                   # parameters; the last column is the target
        self.z = np.concatenate([z.real, z.imag])             # Re(Z^H W Z) = z^T W z
        self.pairs = np.concatenate([pairs.real, pairs.imag])
        self.delays = _delay_factors(omega_rad_s.tobytes(), tau_grid_s.tobytes())

    def fit(self, prefilter=None):
        """``(theta, tau_s, residual)`` of the best stable delay with prefilter ``P``
        (coefficients, highest power first; ``None``: ``s^2``)."""
        s, p, nm, ntau = self.s, self.p, self._MOVING, len(self.tau_grid_s)
        pre = s * s if prefilter is None else np.polyval(prefilter, s)
        weight = 1.0 / (pre.real**2 + pre.imag**2)
        weight = np.concatenate([weight, weight])[:, None]      # rows [Re; Im]
        gram = self.z.T @ (self.z * weight)       # normal equations at zero delay, augmented
        cross = (self.delays @ (self.pairs * weight)).reshape(ntau, nm, p + 1 - nm)
        # unit diagonal (target included), so the batched normal equations stay well conditioned
        scale = np.sqrt(gram.diagonal())
        scale[scale == 0] = 1.0
        inv = 1.0 / scale
        aug = np.repeat((gram * inv * inv[:, None])[None], ntau, axis=0)
        aug[:, :nm, nm:] = cross * inv[nm:] * inv[:nm, None]
        aug[:, nm:, :nm] = np.swapaxes(aug[:, :nm, nm:], 1, 2)
        theta_s = np.linalg.solve(aug[:, :p, :p], aug[:, :p, p:])[..., 0]
        theta = theta_s * (inv[:p] * scale[p])
        resid = gram[p, p] * (1.0 - np.einsum("tp,tp->t", theta_s, aug[:, :p, p]))
        # a LOES of a stable aircraft: delays whose fit is unstable cannot start OEM
        stable = loes.is_stable(theta)
        best = int(np.argmin(np.where(stable, resid, np.inf) if stable.any() else resid))
        tau = float(self.tau_grid_s[best])
        full = np.concatenate([theta[best, :4], [tau], theta[best, 4:]])
        return full, tau, float(resid[best])


@lru_cache(maxsize=2)  # a study has one band and delay range, rarely two
def _delay_factors(omega_bytes, tau_bytes):
    """``[cos(w tau), -sin(w tau)]`` (``ntau x 2n``): ``Re(exp(j w tau) X)`` for every delay
    of the scan is this matrix times ``[Re X; Im X]``."""
    phase = np.frombuffer(tau_bytes)[:, None] * np.frombuffer(omega_bytes)[None, :]
    out = np.concatenate([np.cos(phase), -np.sin(phase)], axis=1)
    out.setflags(write=False)
    return out


def initial_values(u, y, omega_rad_s, tau_grid_s, t_end_s, band_rad_s, sk_iterations=3):
    """EEM initial values: eq. 12 (prefilter ``s^2``), then Steiglitz-McBride iterations.

    The paper's ``1/s^2`` weighting lets the lowest frequencies of the band dominate, where a
    high-order aircraft (a phugoid near 0.1 rad/s, say) is least like its LOES; if it gives no
    stable fit at any delay the prefilter ``(s + w_c)^2``, ``w_c`` the band's geometric centre,
    starts instead. Each iteration then divides the equation by the previous estimate's
    denominator, which moves the equation error toward the output error it approximates.
    """
    scan = _DelayScan(u, y, omega_rad_s, tau_grid_s, t_end_s)
    theta, *_ = scan.fit()
    if not loes.is_stable(theta):
        w_c = float(np.sqrt(band_rad_s[0] * band_rad_s[1]))
        theta, *_ = scan.fit([1, 2 * w_c, w_c**2])
    for _ in range(sk_iterations):
        if not loes.is_stable(theta):
            break
        nxt, *_ = scan.fit([1.0, *theta[2:4]])
        if not loes.is_stable(nxt):
            break
        theta = nxt
    return theta


def _model(theta, omega_rad_s, u, t_end_s):
    g, dg = loes.sensitivities(theta[:5], omega_rad_s)
    yhat = g * u
    jac = dg * u[:, None]
    if t_end_s is not None:
        s = 1j * omega_rad_s
        den = s * s + theta[2] * s + theta[3]
        ends = end_columns(s, t_end_s) / den[:, None]
        trans = ends @ theta[5:9]
        yhat = yhat + trans
        jac[:, 2] -= trans * s / den
        jac[:, 3] -= trans / den
        jac = np.concatenate([jac, ends], axis=1)
    return yhat, jac


def _stack(z):
    return np.concatenate([z.real, z.imag], axis=0)


# the LOES's bounds (bench.loes), the end terms free
_LOWER = np.concatenate([loes.LOWER, np.full(4, -np.inf)])


def _solve(a, b):
    """``a^-1 b`` for a small dense system (LAPACK gesv, without numpy's per-call checks), or
    None if ``a`` is singular."""
    *_, x, info = scipy.linalg.lapack.dgesv(a, b)
    return x if info == 0 else None


def _free_step(damped, g, free):
    """Solution of the damped system in the ``free`` parameters, the others held (0)."""
    if free.all():
        return _solve(damped, g)
    sub_step = _solve(damped[np.ix_(free, free)], g[free])
    if sub_step is None:
        return None
    step = np.zeros(len(g))
    step[free] = sub_step
    return step


def _upper(n, tau_max_s):
    """Upper bounds of ``n`` parameters: the LOES's (``bench.loes.bounds``), end terms free."""
    return np.concatenate([loes.bounds(tau_max_s)[1], np.full(4, np.inf)])[:n]


def _bounded_step(a, g, lam, diag, theta, upper):
    """Damped Gauss-Newton step with an active set: a parameter on a bound whose step points
    outward is held there and the step re-solved for the others."""
    damped = a.copy()
    damped.flat[:: len(a) + 1] += lam * diag
    on_lower = theta <= _LOWER[: len(theta)]
    on_upper = theta >= upper
    free = np.ones(len(theta), dtype=bool)
    for _ in range(len(theta)):
        step = _free_step(damped, g, free)
        if step is None:
            return None
        pinned = free & ((on_lower & (step < 0)) | (on_upper & (step > 0)))
        if not pinned.any():
            return step
        free &= ~pinned
    return None


def oem(u, y, omega_rad_s, theta0, t_end_s=None, max_iter=60, rtol=1e-10, tau_max_s=None):
    """Output-error fit by Levenberg-Marquardt from ``theta0``, the delay at most ``tau_max_s``.

    The normal equations of the stacked real problem ``[Re; Im]`` are formed from complex
    products: ``Re(J^H J)``, ``Re(J^H r)``.
    Returns ``(theta, jac, residual, iterations, converged, reason, tau_on_bound)``.
    """
    upper = _upper(len(theta0), tau_max_s)
    theta = np.minimum(np.array(theta0, dtype=float), upper)
    lower = _LOWER[: len(theta)]
    yhat, jac = _model(theta, omega_rad_s, u, t_end_s)
    r = y - yhat
    cost = 0.5 * np.vdot(r, r).real
    lam = 1e-3
    reason, converged, it = f"iteration limit ({max_iter})", False, 0
    for it in range(1, max_iter + 1):
        jac_h = jac.conj().T
        a = (jac_h @ jac).real
        g = (jac_h @ r).real
        diag = a.diagonal().copy()
        diag[diag == 0] = 1.0
        while True:
            step = _bounded_step(a, g, lam, diag, theta, upper)
            if step is not None:
                trial = np.clip(theta + step, lower, upper)
                yhat_t, jac_t = _model(trial, omega_rad_s, u, t_end_s)
                r_t = y - yhat_t
                cost_t = 0.5 * np.vdot(r_t, r_t).real
                if np.isfinite(cost_t) and cost_t <= cost:
                    break
            lam *= 10.0
            if lam > 1e12:
                reason = "no downhill step (damping limit)"
                # at a minimum the gradient J^T r vanishes against |J| |r| (scale-free test)
                converged = bool(np.linalg.norm(g) <= 1e-6 * np.linalg.norm(jac)
                                 * max(np.linalg.norm(r), 1e-300))
                return theta, jac, r, it, converged, reason, theta[4] in (0.0, upper[4])
        small_step = np.all(np.abs(trial - theta) <= 1e-8 * (np.abs(theta) + 1e-6))
        small_cost = cost - cost_t <= rtol * cost
        theta, jac, r, cost = trial, jac_t, r_t, cost_t
        lam = max(lam / 10.0, 1e-12)
        if small_step or small_cost:
            converged, reason = True, "relative cost change below tolerance"
            break
    # whether a stable estimate on no bound counts is the bench's rule (bench.score.acceptance)
    return theta, jac, r, it, converged, reason, theta[4] in (0.0, upper[4])


@lru_cache(maxsize=32)
def _kernel_cached(n, dt, w0, dw, m):
    w = w0 + dw * np.arange(m)

    def dirichlet(theta):  # sum_{k<n} exp(j theta k dt)
        half = theta * dt / 2.0
        den = np.sin(half)
        near = np.abs(den) < 1e-12
        ratio = np.where(near, n, np.sin(n * half) / np.where(near, 1.0, den))
        return np.exp(1j * half * (n - 1)) * ratio

    dm = dirichlet(w[:, None] - w[None, :])
    dp = dirichlet(w[:, None] + w[None, :])
    c_rr = 0.5 * (dm.real + dp.real)
    c_ii = 0.5 * (dm.real - dp.real)
    c_ri = -0.5 * (dp.imag + dirichlet(w[None, :] - w[:, None]).imag)
    k = np.block([[c_rr, c_ri], [c_ri.T, c_ii]])
    k.setflags(write=False)
    return k


def noise_kernel(n_samples: int, dt: float, omega_rad_s: np.ndarray) -> np.ndarray:
    """Covariance of ``[Re E; Im E] / dt`` for unit white noise of ``n_samples`` (``E`` its
    transform on the uniform grid ``omega_rad_s``)."""
    return _kernel_cached(*_kernel_key(n_samples, dt, omega_rad_s))


def noise_kernel_factor(n_samples: int, dt: float, omega_rad_s: np.ndarray) -> np.ndarray:
    """``W`` with ``W W^T`` = :func:`noise_kernel` to rounding, ``2 points x rank``.

    Time-limited noise has about two degrees of freedom per DFT bin ``2 pi / T`` of the band (its
    real and imaginary parts), so on a grid denser than the bins the rank is far below the size.
    """
    return _factor_cached(*_kernel_key(n_samples, dt, omega_rad_s))


def _kernel_key(n_samples, dt, omega_rad_s):
    dw = float(omega_rad_s[1] - omega_rad_s[0]) if len(omega_rad_s) > 1 else 0.0
    return int(n_samples), float(dt), float(omega_rad_s[0]), dw, len(omega_rad_s)


@lru_cache(maxsize=32)
def _factor_cached(n, dt, w0, dw, m):
    return _factor(_kernel_cached(n, dt, w0, dw, m))


def _factor(kernel):
    # pivoted Cholesky (LAPACK dpstrf) stops at the numerical rank, at its default tolerance
    # n eps max(diag): the Schur complement left over is rounding
    c, piv, rank, _ = scipy.linalg.lapack.dpstrf(kernel, lower=1)
    w = np.empty((len(kernel), rank))
    w[piv - 1] = np.tril(c[:, :rank])
    w.setflags(write=False)
    return w


MISMATCH_DEGREE = 8


def _mismatch_basis(omega_rad_s, u, degree):
    """Columns ``U(w) T_k(x)`` and ``j U(w) T_k(x)``, ``T_k`` Chebyshev in ``x`` ~ log w; for
    ``u`` of shape ``(outputs, n)`` (several outputs stacked) one block of them per output."""
    cheb = _chebyshev(np.asarray(omega_rad_s, dtype=float).tobytes(), degree)
    if np.ndim(u) == 2:
        blocks = [_mismatch_basis(omega_rad_s, uk, degree) for uk in u]
        return scipy.linalg.block_diag(*blocks)
    return np.concatenate([u[:, None] * cheb, 1j * u[:, None] * cheb], axis=1)


@lru_cache(maxsize=8)
def _chebyshev(omega_bytes, degree):
    x = np.log(np.frombuffer(omega_bytes))
    x = 2 * (x - x[0]) / (x[-1] - x[0]) - 1 if len(x) > 1 else x * 0
    cheb = np.polynomial.chebyshev.chebvander(x, degree)
    cheb.setflags(write=False)
    return cheb


def _mismatch_directions(omega_rad_s, u, p, degree=MISMATCH_DEGREE):
    """The stacked mismatch basis the residual is cleared of, or None where the grid is too
    small for it (fewer than 4 rows per fitted direction). ``u`` is ``(n,)`` or, for several
    outputs stacked, ``(outputs, n)``: its size is the number of grid rows."""
    if u is None or np.size(u) <= 2 * (degree + 1) + p:
        return None
    return _stack(_mismatch_basis(omega_rad_s, u, degree))


def covariance(jac, resid, kernel, dt, omega_rad_s=None, u=None, degree=MISMATCH_DEGREE,
               kernel_factor=None, record_s=None):
    """Sandwich covariance of the OEM parameters under white output noise (module docstring).

    The noise variance is estimated from the residual after removing, besides the LOES
    parameters' directions, a smooth model mismatch ``U(w) Delta(w)`` (``Delta`` a Chebyshev
    series of ``degree`` in log w): the difference between a high-order plant and its LOES is
    deterministic, and counting it as noise would inflate the error bars at low noise. Degrees of
    freedom are exact for white noise: ``tr K - tr(H K)`` with ``H`` the hat matrix of both.
    ``kernel_factor`` is :func:`noise_kernel_factor` of the same kernel if at hand (every product
    with ``K`` is taken through it). With ``record_s`` (the record's length ``T``, one output)
    the leakage of the end transients is cleared as well (:func:`_nuisance`). Returns
    ``(cov, sigma_time)``: the covariance and the estimated time-domain noise std.
    """
    jr, rr = _stack(jac), _stack(resid)
    p = jr.shape[1]
    cols = [jr]
    w = _factor(kernel) if kernel_factor is None else kernel_factor
    mismatch = (_mismatch_directions(omega_rad_s, u, p, degree) if record_s is None
                else _nuisance(omega_rad_s, u, p, record_s, w.shape[1]))
    if mismatch is not None:
        cols.append(mismatch)
    cols.append(rr[:, None])
    fitted = np.asfortranarray(np.concatenate(cols, axis=1))
    k = fitted.shape[1] - 1
    # QR of [fitted directions | residual] (Householder): R's last diagonal element is the norm
    # of what the fitted directions leave of the residual, R^-1 orthonormalises the directions
    r_fac = scipy.linalg.lapack.dgeqrf(fitted)[0]
    r_inv = np.triu(scipy.linalg.lapack.dtrtri(r_fac[:k, :k])[0])
    a_inv = r_inv[:p, :p] @ r_inv[:p, :p].T    # (J^T J)^-1 = R11^-1 R11^-T
    wf = w.T @ fitted[:, :k]                   # K = W W^T: x^T K x' = (W^T x)^T (W^T x')
    m = wf[:, :p].T @ wf[:, :p]
    wq = wf @ r_inv                            # W^T Q, Q the orthonormal basis
    dof = np.vdot(w, w) - np.vdot(wq, wq)      # tr K - tr(H K)
    # sigma^2 dt^2; none where the band holds no noise beyond what the fit absorbs
    var_dt2 = float(r_fac[k, k] ** 2) / dof if dof > 0 else float("nan")
    cov = var_dt2 * a_inv @ m @ a_inv
    return cov, float(np.sqrt(var_dt2) / dt)


def identify(record: Record, settings: Settings | None = None) -> Estimate:
    """Identify the LOES of ``record`` with the paper's method (module docstring)."""
    settings = settings or Settings()
    if settings.form != forms.DEFAULT_FORM or record.n_outputs != 1:
        return identify_form(record, settings, forms.get(settings.form))
    omega = uniform_grid(settings.band_rad_s, settings.points)
    return fit_transforms(record, settings, omega, *record_transforms(record, omega))


def fit_transforms(record: Record, settings: Settings, omega, u, y, theta0=None,
                   kernel=None) -> Estimate:
    """Steps 2 and 3 of the ``q`` form on given transforms ``u, y`` of ``record`` on the grid
    ``omega`` (:func:`identify` is this on :func:`record_transforms`); a streaming fit
    (:mod:`bench.identify.streaming`) passes running transforms, its previous ``theta0`` (the
    equation-error step is then skipped: a warm start) and the noise ``kernel``
    (:func:`noise_kernel`) instead of its factor."""
    use_ends = settings.end_terms == "on" or (settings.end_terms == "auto"
                                              and needs_end_terms(record))
    t_end = record.dt * (len(record.time_s) - 1) if use_ends else None
    warm = theta0 is not None
    if warm:  # the previous end terms where it had them, else none yet
        theta0 = np.concatenate([theta0, np.zeros(9 - len(theta0))]) if use_ends else theta0[:5]
    else:
        tau_grid = np.arange(0.0, settings.tau_max_s + _TAU_STEP_S / 2, _TAU_STEP_S)
        theta0 = initial_values(u, y, omega, tau_grid, t_end, settings.band_rad_s)
    fit = oem(u, y, omega, theta0, t_end, max_iter=settings.max_iter,
              tau_max_s=settings.tau_max_s)
    return finish(record, settings, omega, u, theta0, fit, use_ends, warm=warm, kernel=kernel)


def finish(record: Record, settings: Settings, omega, u, theta0, fit, use_ends, warm=False,
           kernel=None) -> Estimate:
    """The estimate of the q form from the output error's result ``fit`` (:func:`oem`'s tuple):
    the white and coloured covariances, the standard errors and ``extra``; ``warm``: ``theta0``
    is a previous estimate, not the equation error's; ``kernel``: the noise kernel given whole
    (:func:`fit_transforms`)."""
    theta, jac, resid, iters, converged, reason, on_bound = fit
    if not loes.is_stable(theta0) and not converged:
        reason = f"{reason}; the equation-error step found no stable LOES at any delay"
    n = len(record.outputs)
    kind = colcov.choice(settings)   # bench.identify.covariance: white and coloured bounds
    w = None if kernel is not None else noise_kernel_factor(n, record.dt, omega)
    cv = colcov.covariances(_stack(jac), _stack(resid), w, omega, n * record.dt,
                            _nuisance(omega, u, jac.shape[1], n * record.dt,
                                      _noise_rank(w, kernel)),
                            kernel=kernel)
    cov, sigma = cv[f"cov_{kind}"], float(np.sqrt(cv["var_white"]) / record.dt)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    cost = 0.5 * float(np.vdot(resid, resid).real)
    extra = {"eem": (None if warm else
                     dict(zip(loes.PARAMS, (float(x) for x in theta0[:5]), strict=True))),
             "end_terms": bool(use_ends), "tau_on_bound": bool(on_bound),
             "noise_std_estimate": sigma, "grid_points": len(omega),
             "grid": "uniform", "hold": record.hold, "covariance": colcov.label(kind),
             "std_error_white": colcov.named_std(theta, cv["cov_white"]),
             "std_error_coloured": colcov.named_std(theta, cv["cov_coloured"]),
             "cost_definition": "1/2 |Y - G U|^2 over the grid (seed paper eq. 16)"}
    if use_ends:
        extra["end_term_values"] = [float(x) for x in theta[5:9]]
    return Estimate(method=NAME, theta=theta[:5], std_theta=std[:5], cov=cov[:5, :5], cost=cost,
                    iterations=iters, converged=converged, reason=reason,
                    band_rad_s=tuple(settings.band_rad_s), extra=extra)


LEAK_DEGREE = 3
"""Degree (Chebyshev, log w) of the start and end transients' leakage directions: 16 real
directions, against 36 for degree 8 (first tried, 0.95-1.14 on the F-16 too), so that a 30 s
record's band keeps most of its noise degrees of freedom."""


def _nuisance(omega_rad_s, u, p, record_s, noise_rank):
    """Directions the residual is cleared of before its noise is estimated (module docstring):
    the smooth mismatch ``U(w) Delta(w)`` (:func:`_mismatch_directions`) and the leakage of the
    record's end transients, ``I(w) - exp(-j w T) E(w)`` with ``I``, ``E`` smooth (the response
    to the states at the record's start and end: Pintelon & Schoukens, 2nd ed., ch. 6, the
    transient term of a finite record), Chebyshev series of :data:`LEAK_DEGREE` in log w with
    complex coefficients. A set is used only while the directions with the LOES's ``p`` take at
    most half of ``noise_rank``, the real degrees of freedom of the band's noise (the kernel's
    rank): the leakage first dropped, then the mismatch; None where neither fits."""
    mismatch = _mismatch_directions(omega_rad_s, u, p)
    if mismatch is None or 2 * (p + mismatch.shape[1]) > noise_rank:
        return None
    cheb = _chebyshev(np.asarray(omega_rad_s, dtype=float).tobytes(), MISMATCH_DEGREE)
    cheb = cheb[:, : LEAK_DEGREE + 1]         # T_0 .. T_LEAK_DEGREE of the same variable
    late = np.exp(-1j * np.asarray(omega_rad_s) * record_s)[:, None]
    leak = _stack(np.concatenate([cheb, 1j * cheb, late * cheb, 1j * late * cheb], axis=1))
    if 2 * (p + mismatch.shape[1] + leak.shape[1]) > noise_rank:
        return mismatch
    return np.concatenate([mismatch, leak], axis=1)


def _noise_rank(w, kernel) -> int:
    """The real degrees of freedom of the band's noise: the rank of the kernel's factor
    (:func:`_factor`'s pivoted Cholesky stops at it), for a kernel given whole (the streaming
    identifier's running one) the same rank of that kernel."""
    if w is not None:
        return int(w.shape[1])
    return int(scipy.linalg.lapack.dpstrf(np.asarray(kernel, dtype=float), lower=1)[2])


def _stacked_kernel_factor(w, outputs):
    """Factor of the kernel of independent white noise on ``outputs`` stacked outputs, rows in
    the order of ``_stack`` of the stacked transforms: ``[Re y_1 .. Re y_k; Im y_1 .. Im y_k]``."""
    n = len(w) // 2
    eye = np.eye(outputs)
    return np.concatenate([np.kron(eye, w[:n]), np.kron(eye, w[n:])])


def _form_delay_scan(form, u, ys, omega, tau_grid, scales):
    """Each output's delay: for every delay of the scan the equation-error fit of that output
    alone (the shared denominator fitted to it), scored by its output error ``|Y - G U|``; the
    delay of the smallest whose fit is stable. The output error, not the equation error, scores
    the delays because a numerator of order 2 trades a delay for its leading coefficient in the
    linear equation (``e^{-tau s} ~ 1 - tau s``) but not in the response's phase."""
    s = 1j * np.asarray(omega)
    taus = []
    for k in range(form.n_outputs):
        one = dataclasses.replace(form, outputs=(form.outputs[k],),
                                  num_orders=(form.num_orders[k],), delays=(form.delays[k],))
        best, best_tau = np.inf, 0.0
        for tau in tau_grid:
            nums, den, _ = forms.equation_error(one, u, ys[k:k + 1], omega, [tau],
                                                scales=scales[k:k + 1])
            if not (den[-1] > 0 and np.all(np.roots(den).real <= 0)):
                continue
            g = np.polyval(nums[0], s) / np.polyval(den, s) * np.exp(-s * tau)
            resid = float(np.sum(np.abs(ys[k] - g * u) ** 2))
            if resid < best:
                best, best_tau = resid, float(tau)
        taus.append(best_tau)
    return np.array(taus)


def _numerator_delay_scan(form, u, ys, omega, tau_grid, den):
    """Each output's delay with the denominator ``den`` held: for a fixed delay the output error
    ``|Y_k - N_k e^{-tau s} U / D|^2`` is linear in ``N_k``, so every delay of the scan is an
    exact output-error fit of the numerator; the smallest residual's delay."""
    s = 1j * np.asarray(omega)
    base = u / np.polyval(den, s)
    taus = []
    for m, yk in zip(form.num_orders, ys, strict=True):
        powers = np.column_stack([base * s ** (m - j) for j in range(m + 1)])
        best, best_tau = np.inf, 0.0
        for tau in tau_grid:
            a = powers * np.exp(-s * tau)[:, None]
            a_r, b_r = _stack(a), _stack(yk)
            x, *_ = np.linalg.lstsq(a_r, b_r, rcond=None)
            resid = float(np.sum((a_r @ x - b_r) ** 2))
            if resid < best:
                best, best_tau = resid, float(tau)
        taus.append(best_tau)
    return np.array(taus)


def _joint_eem(form, u, ys, omega, taus, scales, sk_iterations):
    """The joint equation-error fit for fixed delays with Steiglitz-McBride steps:
    ``(theta, den)``, theta None where no step has the form's structure."""
    nums, den, _ = forms.equation_error(form, u, ys, omega, taus, scales=scales)
    theta = form.from_coefficients(nums, den, taus)
    for _ in range(sk_iterations):
        if theta is None or not form.is_stable(theta):
            break
        nums, nxt_den, _ = forms.equation_error(form, u, ys, omega, taus, prefilter=den,
                                                scales=scales)
        nxt = form.from_coefficients(nums, nxt_den, taus)
        if nxt is None or not form.is_stable(nxt):
            break
        theta, den = nxt, nxt_den
    return theta, den


def form_initial_values(form, u, ys, omega, tau_grid, scales, sk_iterations=3):
    """Equation-error start of a form's output error: delays scanned per output, the joint
    linear fit with Steiglitz-McBride steps (prefilter: the previous denominator), then each
    delay re-scanned with that denominator held (:func:`_numerator_delay_scan`) and the joint
    fit repeated; None where no step gives the form's structure."""
    taus = _form_delay_scan(form, u, ys, omega, tau_grid, scales)
    theta, den = _joint_eem(form, u, ys, omega, taus, scales, sk_iterations)
    if theta is None or not form.is_stable(theta):
        return theta
    taus = _numerator_delay_scan(form, u, ys, omega, tau_grid, den)
    again, _ = _joint_eem(form, u, ys, omega, taus, scales, sk_iterations)
    return again if again is not None and form.is_stable(again) else theta


def _form_default_start(form, band_rad_s):
    """A start inside the form's bounds where the equation error gives none: unit gains,
    modes at the band's geometric centre, damping 0.7, no delay."""
    w_c = float(np.sqrt(band_rad_s[0] * band_rad_s[1]))
    values = {"a1": 1.4 * w_c, "a0": w_c**2, "t_r_s": 1.0 / w_c, "zeta_phi": 0.7,
              "omega_phi_rad_s": w_c, "zeta_d": 0.7, "omega_d_rad_s": w_c}
    return np.array([values.get(p, 0.0 if p in form.delays else 1.0) for p in form.params])


def _weighted(form, theta, omega, u, ys, weights):
    """Stacked complex residuals ``w_k (Y_k - G_k U)`` and their Jacobian ``w_k dG_k/dtheta U``."""
    g, dg = form.sensitivities(theta, omega)
    resid = (weights[:, None] * (ys - g * u)).reshape(-1)
    jac = (weights[:, None, None] * dg * u[None, :, None]).reshape(-1, form.n_params)
    return resid, jac


def form_oem(form, u, ys, omega, theta0, weights, tau_max_s, max_iter):
    """Output error over every output (stacked, weighted residuals), bounded trust-region
    least squares in the form's named parameters. Returns ``(theta, iterations, converged,
    reason)``."""
    lower, upper = form.bounds(tau_max_s)
    upper = np.maximum(upper, lower + 1e-12)  # tau_max_s = 0: a delay held at 0
    fun, jac = _residual_and_jacobian(form, omega, u, ys, weights)
    start = np.clip(theta0, lower, upper)
    sol = scipy.optimize.least_squares(fun, start, jac=jac, bounds=(lower, upper),
                                       method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12,
                                       gtol=1e-12, max_nfev=20 * max_iter)
    converged = bool(sol.status > 0)  # stability and bounds: the bench's acceptance rule
    reason = sol.message if converged else f"iteration limit ({20 * max_iter} evaluations)"
    return sol.x, int(sol.nfev), converged, reason


def _residual_and_jacobian(form, omega, u, ys, weights):
    """``fun(theta)``, ``jac(theta)`` of :func:`form_oem`'s least squares: one
    :func:`_weighted` per distinct ``theta`` (least_squares asks for the Jacobian at the point
    whose residual it has just evaluated), the same values as evaluating each on its own."""
    last = {}

    def both(theta):
        if "theta" not in last or not np.array_equal(last["theta"], theta):
            r, j = _weighted(form, theta, omega, u, ys, weights)
            last.update(theta=np.array(theta, copy=True), r=_stack(r), j=-_stack(j))
        return last

    return (lambda theta: both(theta)["r"].copy()), (lambda theta: both(theta)["j"].copy())


def identify_form(record: Record, settings: Settings, form: forms.Form) -> Estimate:
    """The paper's method for any LOES form, every output jointly (module docstring)."""
    problem = forms.form_problem(form.name, record.n_outputs)
    if problem:
        raise IdentificationError(f"{record.source or 'record'}: {problem}")
    if settings.end_terms == "on":
        raise IdentificationError(f"identify.end_terms 'on': end terms are modelled for the "
                                  f"form 'q' only, not {form.name!r}")
    omega = uniform_grid(settings.band_rad_s, settings.points)
    u, ys = record_transforms(record, omega)
    ys = np.atleast_2d(ys)
    tau_grid = np.arange(0.0, settings.tau_max_s + _TAU_STEP_S / 2, _TAU_STEP_S)
    scales = np.sqrt(np.mean(np.abs(ys) ** 2, axis=1))
    scales[scales == 0] = 1.0
    theta0 = form_initial_values(form, u, ys, omega, tau_grid, scales)
    from_eem = theta0 is not None and form.within_bounds(theta0)
    if not from_eem:
        theta0 = _form_default_start(form, settings.band_rad_s)
    n, dt = len(record.time_s), record.dt
    w1 = noise_kernel_factor(n, dt, omega)
    rms = np.sqrt(np.mean(record.output_columns() ** 2, axis=1))
    weights = 1.0 / scales
    theta = _best_start(form, record, settings, u, ys, omega, theta0, weights)
    for _ in range(3):  # fit, noise std per output from its residual, refit with 1/std weights
        theta, iters, converged, reason = form_oem(form, u, ys, omega, theta, weights,
                                                   settings.tau_max_s, settings.max_iter)
        sigmas = _output_noise(form, theta, omega, u, ys, w1, dt)
        if not np.all(np.isfinite(sigmas)):  # no noise left beyond the fit: keep the weights
            break
        weights = 1.0 / np.maximum(sigmas, 1e-9 * rms)
    resid, jac = _weighted(form, theta, omega, u, ys, weights)
    wk = _stacked_kernel_factor(w1, form.n_outputs)
    cov, sigma = covariance(jac, resid, wk @ wk.T, dt, omega, np.tile(u, (form.n_outputs, 1)),
                            kernel_factor=wk)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    g = form.response(theta, omega)
    cost = 0.5 * float(np.sum(np.abs(ys - g * u) ** 2))
    if not from_eem and not converged:
        reason = f"{reason}; the equation-error step found no stable LOES of the form"
    extra = {"eem": (dict(zip(form.params, (float(x) for x in theta0), strict=True))
                     if from_eem else None),
             "outputs": list(record.output_names or form.outputs),
             "noise_std_estimate": [float(x) for x in sigmas], "covariance": colcov.label("white"),
             "weighted_noise_std": sigma, "grid_points": len(omega), "grid": "uniform",
             "hold": record.hold, "end_terms": False,
             "cost_definition": "1/2 sum_k |Y_k - G_k U|^2 over the grid and the outputs"}
    return Estimate(method=NAME, theta=theta, std_theta=std, cov=cov, cost=cost,
                    iterations=iters, converged=converged, reason=reason,
                    band_rad_s=tuple(settings.band_rad_s), extra=extra, form=form.name)


def _best_start(form, record, settings, u, ys, omega, theta0, weights):
    """The start of the joint fit: ``theta0`` (the equation error's), or for a form composed of
    single-output parts (``Form.parts``: the lateral pair of p and beta) whichever of it and the
    composition of the parts' own fits (each part by :func:`identify_form` on its output) the
    form's output-error cost, after a first fit from each, finds lower."""
    composed = _composed_start(form, record, settings)
    if composed is None:
        return theta0
    best, best_cost = theta0, np.inf
    for start in (theta0, composed):
        theta, *_ = form_oem(form, u, ys, omega, start, weights, settings.tau_max_s,
                             settings.max_iter)
        resid, _ = _weighted(form, theta, omega, u, ys, weights)
        cost = float(np.vdot(resid, resid).real)
        if cost < best_cost:
            best, best_cost = theta, cost
    return best


def _composed_start(form, record, settings):
    if not form.parts:
        return None
    thetas = []
    for k, part in enumerate(form.parts):
        one = Record(record.time_s, record.inputs, record.output_columns()[k], record.hold)
        est = identify_form(one, dataclasses.replace(settings, form=part), forms.get(part))
        thetas.append(est.theta if est.converged and np.all(np.isfinite(est.theta)) else None)
    theta = form.compose(thetas)
    return theta if theta is not None and form.within_bounds(theta) else None


def _output_noise(form, theta, omega, u, ys, w1, dt):
    """Each output's time-domain noise std from its own residual, by :func:`covariance`'s
    estimate with the parameters that shape that output."""
    resid, jac = _weighted(form, theta, omega, u, ys, np.ones(form.n_outputs))
    m = len(omega)
    out = []
    for k in range(form.n_outputs):
        jk = jac[k * m:(k + 1) * m]
        used = np.linalg.norm(jk, axis=0) > 0
        _, sigma = covariance(jk[:, used], resid[k * m:(k + 1) * m], None, dt, omega, u,
                              kernel_factor=w1)
        out.append(sigma)
    return np.array(out)
