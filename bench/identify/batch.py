"""Batched czt-eem-oem: the Monte Carlo runs of a case identified together.

The runs of a case share their time grid, hold, band and delay scan, so the steps of
:mod:`bench.identify.czt_eem_oem` are taken for all of them at once: one Chirp-Z transform of
every record (``scipy.signal.CZT`` along an axis), the equation-error delay scan and its
Steiglitz-McBride iterations as stacked normal equations, and the Levenberg-Marquardt output
error as one loop over stacked Jacobians in which each run keeps its own damping, its own
step acceptance and its own stopping test (a run that has converged drops out). The covariance
and the estimate of each run are czt-eem-oem's own (``czt_eem_oem.finish``).

Bit for bit the same estimates as one at a time: every stacked product is a product per run
(numpy's stacked ``matmul`` and ``solve`` call BLAS and LAPACK once per slice, on the single
run's shapes), every reduction the single run's own (``np.vdot`` per row), and each damped step
czt-eem-oem's own ``_bounded_step``; so a run's numbers depend neither on the batch's size nor on
the other runs in it (``tests/test_batch.py`` checks both). Not batched, and identified one at
a time: other forms than ``q``, records whose end terms are modelled, records on another grid
than the first's, and a batch whose stacked equation error is singular.
"""

from __future__ import annotations

import numpy as np

from bench import forms, loes
from bench.errors import BenchError
from bench.identify import czt_eem_oem as ceo
from bench.identify.base import Settings, czt_transform, hold_factor, uniform_grid
from bench.record import Record

__all__ = ["identify_batch", "batchable", "transforms"]

_DIRECT = (BenchError, np.linalg.LinAlgError, ValueError, FloatingPointError)


def batchable(settings: Settings, method: str) -> bool:
    """Whether runs of ``method`` with ``settings`` go through the batch: the registered
    czt-eem-oem (not a plugin registered under its name) and the q form."""
    from bench import identify as identifiers

    return (method == ceo.NAME and identifiers.get(method) is ceo.identify
            and settings.form == forms.DEFAULT_FORM)


def transforms(records: list[Record], omega_rad_s) -> tuple[np.ndarray, np.ndarray]:
    """``(U, Y)`` of every record (rows), as :func:`bench.identify.base.record_transforms`:
    the trapezoid rule for the output, the hold undone for a held input."""
    dt = records[0].dt
    n = len(records[0].time_s)
    late = np.exp(-1j * omega_rad_s * dt * (n - 1))
    ys = np.array([r.outputs for r in records], dtype=float)
    xs = np.array([r.inputs for r in records], dtype=float)
    y = czt_transform(ys, dt, omega_rad_s) - 0.5 * dt * (ys[:, :1] + ys[:, -1:] * late)
    if records[0].hold == "zoh":
        u = czt_transform(xs[:, :-1], dt, omega_rad_s) * hold_factor(omega_rad_s, dt, "zoh")
    else:
        u = czt_transform(xs, dt, omega_rad_s) - 0.5 * dt * (xs[:, :1] + xs[:, -1:] * late)
    return u, y


def _same_grid(records) -> bool:
    first = records[0]
    return all(r.n_outputs == 1 and r.hold == first.hold and len(r.time_s) == len(first.time_s)
               and r.dt == first.dt for r in records)


def identify_batch(records: list[Record], settings: Settings | None = None) -> list:
    """czt-eem-oem of every record: a list of :class:`~bench.identify.base.Estimate`, or for a
    run whose identification raised, the exception (one at a time it would have raised it).

    Records must share their time grid and hold (the runs of one case); where they do not, or
    the form is not ``q``, each is identified on its own.
    """
    settings = settings or Settings()
    out: list = [None] * len(records)
    single = list(range(len(records)))
    if records and settings.form == forms.DEFAULT_FORM and _same_grid(records):
        try:
            single = _batched(records, settings, out)
        except np.linalg.LinAlgError:  # a singular stacked equation error: each on its own
            out = [None] * len(records)
            single = list(range(len(records)))
    for i in single:
        try:
            out[i] = ceo.identify(records[i], settings)
        except _DIRECT as exc:
            out[i] = exc
    return out


def _batched(records, settings, out) -> list[int]:
    """Fill ``out`` for the runs the batch covers; return the indices of the others."""
    use_ends = [settings.end_terms == "on" or (settings.end_terms == "auto"
                                               and ceo.needs_end_terms(r)) for r in records]
    idx = [i for i, e in enumerate(use_ends) if not e]
    rest = [i for i, e in enumerate(use_ends) if e]
    if not idx:
        return rest
    recs = [records[i] for i in idx]
    omega = uniform_grid(settings.band_rad_s, settings.points)
    u, y = transforms(recs, omega)
    tau_grid = np.arange(0.0, settings.tau_max_s + ceo._TAU_STEP_S / 2, ceo._TAU_STEP_S)
    theta0 = _initial_values(u, y, omega, tau_grid, settings.band_rad_s)
    fits = _oem(u, y, omega, theta0, settings.max_iter, settings.tau_max_s)
    for j, i in enumerate(idx):
        try:
            out[i] = ceo.finish(records[i], settings, omega, u[j], theta0[j], fits[j], False)
        except _DIRECT as exc:
            out[i] = exc
    return rest


def _scan(u, y, omega, tau_grid):
    """The stacked delay scan of every run (``czt_eem_oem._DelayScan``, one per row)."""
    s = 1j * omega
    z = np.stack([u * s, u, -y * s, -y, y * s**2], axis=2)          # (R, m, 5)
    mv = ceo._DelayScan._MOVING
    pairs = (z[:, :, :mv].conj()[:, :, :, None] * z[:, :, None, mv:]).reshape(
        z.shape[0], len(s), -1)
    zr = np.concatenate([z.real, z.imag], axis=1)                    # (R, 2m, 5)
    pr = np.concatenate([pairs.real, pairs.imag], axis=1)            # (R, 2m, 6)
    delays = ceo._delay_factors(omega.tobytes(), tau_grid.tobytes())
    return s, zr, pr, delays


def _scan_fit(scan, pre, tau_grid):
    """``czt_eem_oem._DelayScan.fit`` for every run of ``scan`` with its prefilter values
    ``pre`` (``R x m``): ``theta`` (``R x 5``, the delay in place)."""
    s, zr, pr, delays = scan
    n_runs, p, nm, ntau = zr.shape[0], zr.shape[2] - 1, ceo._DelayScan._MOVING, len(tau_grid)
    weight = 1.0 / (pre.real**2 + pre.imag**2)
    weight = np.concatenate([weight, weight], axis=1)[:, :, None]
    gram = np.swapaxes(zr, 1, 2) @ (zr * weight)                    # (R, 5, 5)
    # one product per run (each run's slice the single run's product, not one wide GEMM whose
    # blocking would change a run's bits with the batch's size)
    cross = (delays @ (pr * weight)).reshape(n_runs, ntau, nm, p + 1 - nm)
    scale = np.sqrt(np.einsum("rii->ri", gram))
    scale[scale == 0] = 1.0
    inv = 1.0 / scale
    aug = np.repeat((gram * inv[:, None, :] * inv[:, :, None])[:, None], ntau, axis=1)
    aug[:, :, :nm, nm:] = cross * inv[:, None, None, nm:] * inv[:, None, :nm, None]
    aug[:, :, nm:, :nm] = np.swapaxes(aug[:, :, :nm, nm:], 2, 3)
    theta_s = np.linalg.solve(aug[:, :, :p, :p], aug[:, :, :p, p:])[..., 0]
    theta = theta_s * (inv[:, None, :p] * scale[:, None, p:])
    resid = gram[:, None, p, p] * (1.0 - np.einsum("rtp,rtp->rt", theta_s, aug[:, :, :p, p]))
    stable = loes.is_stable(theta)
    masked = np.where(stable, resid, np.inf)
    best = np.where(stable.any(axis=1), np.argmin(masked, axis=1), np.argmin(resid, axis=1))
    rows = np.arange(n_runs)
    full = theta[rows, best]
    return np.column_stack([full[:, :4], tau_grid[best]])


def _prefilter(s, coeffs):
    """``np.polyval`` of each row of ``coeffs`` at ``s`` (Horner, as polyval)."""
    y = np.zeros((coeffs.shape[0], len(s)), dtype=complex)
    for k in range(coeffs.shape[1]):
        y = y * s + coeffs[:, k:k + 1]
    return y


def _initial_values(u, y, omega, tau_grid, band_rad_s, sk_iterations=3):
    """``czt_eem_oem.initial_values`` of every run."""
    scan = _scan(u, y, omega, tau_grid)
    s = scan[0]
    n_runs = u.shape[0]
    theta = _scan_fit(scan, np.broadcast_to(s * s, (n_runs, len(s))), tau_grid)
    bad = ~loes.is_stable(theta)
    if bad.any():
        w_c = float(np.sqrt(band_rad_s[0] * band_rad_s[1]))
        coeffs = np.tile([1.0, 2 * w_c, w_c**2], (int(bad.sum()), 1))
        sub = tuple(a[bad] for a in scan[1:3])
        theta[bad] = _scan_fit((s, *sub, scan[3]), _prefilter(s, coeffs), tau_grid)
    going = loes.is_stable(theta)
    for _ in range(sk_iterations):
        if not going.any():
            break
        sub = tuple(a[going] for a in scan[1:3])
        coeffs = np.column_stack([np.ones(int(going.sum())), theta[going, 2:4]])
        nxt = _scan_fit((s, *sub, scan[3]), _prefilter(s, coeffs), tau_grid)
        ok = loes.is_stable(nxt)
        where = np.flatnonzero(going)
        theta[where[ok]] = nxt[ok]
        going[where[~ok]] = False
    return theta


def _model(theta, omega, u):
    """``czt_eem_oem._model`` (no end terms) of every row of ``theta`` (``R x 5``)."""
    b1, b0, a1, a0, tau = (theta[:, k:k + 1] for k in range(5))
    s = 1j * omega
    den = s * s + a1 * s + a0
    delay = np.exp(-s * tau)
    g = (b1 * s + b0) / den * delay
    jac = np.stack([s * delay / den, delay / den, -g * s / den, -g / den, -s * g], axis=2)
    return g * u, jac * u[:, :, None]


def _half_norm2(r):
    """``0.5 |r_k|^2`` of every row, by czt_eem_oem.oem's own ``np.vdot`` (the same bits)."""
    return np.array([0.5 * np.vdot(row, row).real for row in r])


def _oem(u, y, omega, theta0, max_iter, tau_max_s, rtol=1e-10):
    """``czt_eem_oem.oem`` (no end terms) of every run: a list of its result tuples.

    The model, the normal equations and the trials are stacked (each run's slice the single
    run's arithmetic); each run's damped step is ``czt_eem_oem._bounded_step`` itself (its
    active set, LAPACK gesv), its damping and its stopping test its own, so every run takes
    the steps it takes alone and leaves the loop when it converges.
    """
    n_runs = u.shape[0]
    upper = ceo._upper(5, tau_max_s)
    lower = ceo._LOWER[:5]
    theta = np.minimum(np.array(theta0, dtype=float), upper)
    yhat, jac = _model(theta, omega, u)
    r = y - yhat
    cost = _half_norm2(r)
    lam = np.full(n_runs, 1e-3)
    results: list = [None] * n_runs
    active = np.ones(n_runs, dtype=bool)
    for it in range(1, max_iter + 1):
        act = np.flatnonzero(active)
        if not len(act):
            break
        jh = np.conj(np.swapaxes(jac[act], 1, 2))
        a = (jh @ jac[act]).real
        g = np.array([(jh[j] @ r[k]).real for j, k in enumerate(act)])
        diag = np.einsum("rii->ri", a).copy()
        diag[diag == 0] = 1.0
        trying, accepted = list(range(len(act))), []   # positions in act

        def more_damping(j, again, act=act, g=g, it=it):
            """czt_eem_oem.oem's ``lam *= 10``: retry, or its damping-limit return."""
            k = act[j]
            lam[k] *= 10.0
            if lam[k] > 1e12:
                results[k] = _damping_limit(theta[k], jac[k], r[k], g[j], it, upper)
                active[k] = False
            else:
                again.append(j)

        while trying:
            again, tried, steps = [], [], []
            for j in trying:
                k = act[j]
                step = ceo._bounded_step(a[j], g[j], lam[k], diag[j], theta[k], upper)
                if step is None:
                    more_damping(j, again)
                else:
                    tried.append(j)
                    steps.append(step)
            if tried:
                ks = act[tried]
                trial = np.clip(theta[ks] + np.array(steps), lower, upper)
                yhat_t, jac_t = _model(trial, omega, u[ks])
                r_t = y[ks] - yhat_t
                cost_t = _half_norm2(r_t)
                for e, j in enumerate(tried):
                    if np.isfinite(cost_t[e]) and cost_t[e] <= cost[act[j]]:
                        accepted.append((act[j], trial[e], jac_t[e], r_t[e], cost_t[e]))
                    else:
                        more_damping(j, again)
            trying = again
        for k, trial_k, jac_k, r_k, cost_k in accepted:
            small_step = np.all(np.abs(trial_k - theta[k]) <= 1e-8 * (np.abs(theta[k]) + 1e-6))
            small_cost = cost[k] - cost_k <= rtol * cost[k]
            theta[k], jac[k], r[k], cost[k] = trial_k, jac_k, r_k, cost_k
            lam[k] = max(lam[k] / 10.0, 1e-12)
            if small_step or small_cost:
                results[k] = _ended(theta[k], jac[k], r[k], it, True,
                                    "relative cost change below tolerance", upper)
                active[k] = False
    for k in np.flatnonzero(active):
        results[k] = _ended(theta[k], jac[k], r[k], max_iter, False,
                            f"iteration limit ({max_iter})", upper)
    return results


def _damping_limit(theta, jac, r, g, it, upper):
    """czt_eem_oem.oem's return at its damping limit (no downhill step)."""
    converged = bool(np.linalg.norm(g) <= 1e-6 * np.linalg.norm(jac)
                     * max(np.linalg.norm(r), 1e-300))
    return (theta.copy(), jac.copy(), r.copy(), it, converged,
            "no downhill step (damping limit)", theta[4] in (0.0, upper[4]))


def _ended(theta, jac, r, it, converged, reason, upper):
    if not loes.is_stable(theta):
        converged, reason = False, loes.UNSTABLE_REASON
    return theta.copy(), jac.copy(), r.copy(), it, converged, reason, theta[4] in (0.0, upper[4])
