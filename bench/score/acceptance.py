"""Acceptance of estimates: the bench's one rule, applied to every estimate of every identifier.

No identifier certifies its own estimate (the judge apart from the judged, as scikit-learn's
``utils/estimator_checks.py`` runs one set of checks on every estimator). An identifier reports
how its fit ended (``Estimate.converged``, ``reason``, ``iterations``); the bench then decides,
here, whether the estimate counts in statistics, levels and reports. The rule works on any LOES
form of :mod:`bench.forms` through its :class:`~bench.forms.Form` (polynomials, bounds,
stability), so a plugin identifier and every form are judged alike.

The checks, in the order a refusal names the first one broken:

``identifier_failed``
    The identifier says its fit did not end at a minimum (``converged`` False: an iteration
    limit, too few points in the band, a documented :class:`~bench.errors.BenchError` while it
    ran).
``not_finite``
    A parameter is NaN or infinite.
``unstable``
    The form's stability policy (:meth:`bench.forms.Form.is_stable`: every root of the
    denominator in the closed left half plane, ``D(0) > 0``; for the q form ``a1 >= 0``,
    ``a0 > 0``, ``bench.loes.is_stable``): a stable aircraft's LOES.
``delay_beyond_record``
    A delay at least as long as the record: the record cannot show it.
``on_bound``
    A parameter within :data:`BOUND_TOL` of an artificial bound of the fit: a finite bound of
    :meth:`bench.forms.Form.bounds` other than a delay's lower bound 0 (q: ``a0 = 1e-9``,
    ``a1 = 0``; p: ``t_r_s = 1e-6``; beta, p-dr, lateral: ``zeta_d = 0``, ``omega = 1e-9``), or
    a delay at or above ``tau_max_s``, the user's upper bound of the delay (an identifier that
    does not bound its delay, as ``fft-ls``, is held to the same bound). A delay of 0 is a
    physical bound (a fly-by-wire aircraft may have almost none: the F-16's equivalent delay
    is 1.4 ms) and counts. A parameter its bounds fix (``tau_max_s = 0``) is exempt.
``pole_outside_band``
    A pole of the LOES (a root of the form's denominator) with magnitude outside the fit band
    widened by :data:`BAND_FACTOR` on each side: a response fit over the band holds
    information on the dynamics there only, so a pole outside it is the optimiser's, not the
    data's (``bench.loes.poles_in_band``'s rule, which fft-ls and cifer-mil applied
    themselves). With a factor of 1 both roots of ``s^2 + a1 s + a0`` lie in ``[lo, hi]``,
    so their ratio is at most ``hi / lo`` and ``zeta = (r + 1/r) / 2`` with ``r =
    sqrt(p2 / p1)``: on 0.1-10 rad/s zeta is capped at ``(10 + 0.1) / 2 = 5.05`` (at omega
    = 1 rad/s, the band's geometric centre), and omega lies in the band.
``non_minimum_phase``
    Where a form declares it (``Form.minimum_phase``: the outputs whose numerator must have
    no zero in the right half plane), a zero with positive real part. The pitch-rate
    numerator ``b1 s + b0`` of the q and q+nz forms declares it: ``1/T_theta2 = b0 / b1`` is
    a positive lift time constant (MIL-STD-1797A 4.2.1.2, ``T_theta2``); a negative one is
    no pitch-rate LOES of a conventional aircraft. Forms whose zeros may lie anywhere (nz's
    none, beta's ``b1_beta s + b0_beta``, the roll dipole) declare nothing.
``bad_standard_error``
    A standard error of a free parameter that is not finite or not positive: the estimate's
    error bar is undefined. A delay with a standard error of exactly 0 is one the identifier
    held fixed (a delay known beforehand, as SIDPAC lets a user fix it): not estimated, so it
    has no error bar to judge.

Two more categories come from :func:`failure`, not from an estimate: ``identifier_failed``
for a documented failure raised while identifying (:class:`~bench.errors.BenchError`), and
``bug`` for any other exception (its traceback kept by the caller).

Example
-------
>>> import numpy as np
>>> from bench import loes
>>> from bench.identify.base import Estimate
>>> est = Estimate("demo", loes.from_modal(0.7, 2.0, 0.5, 0.1), np.full(5, 0.01),
...                np.eye(5) * 1e-4, 0.0, 5, True, "ok", (0.1, 10.0))
>>> judge(est, tau_max_s=0.3, record_s=30.0).accepted
True
>>> est.theta[3] = 1e-9
>>> judge(est, tau_max_s=0.3, record_s=30.0).refusal
'on_bound'
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench import forms

__all__ = ["CATEGORIES", "BAND_FACTOR", "BOUND_TOL", "Decision", "ACCEPTED", "judge", "failure",
           "FAILED", "BUG", "IDENTIFIER_FAILED"]

IDENTIFIER_FAILED, BUG = "identifier_failed", "bug"
CATEGORIES = ("not_finite", "unstable", "non_minimum_phase", "pole_outside_band", "on_bound",
              "delay_beyond_record", "bad_standard_error", IDENTIFIER_FAILED, BUG)
"""The fixed refusal categories (interface v1, "Acceptance of estimates")."""
FAILED = (IDENTIFIER_FAILED, BUG)
"""Categories of runs that produced no estimate to judge (as against a refused estimate)."""

BAND_FACTOR = 1.0
"""Poles may lie within ``[lo / BAND_FACTOR, hi * BAND_FACTOR]`` of the fit band ``[lo, hi]``
(1: the band itself, the rule fft-ls and cifer-mil applied before the bench did)."""
BOUND_TOL = 1e-6
"""A parameter within ``BOUND_TOL * max(1, |bound|)`` of an artificial bound is on it (in the
parameter's own units: 1 microsecond for a delay, ``a1 <= 1e-6`` for the q form's damping
term); a trust-region fit stops strictly inside its bounds, a projected one on them."""


@dataclass(frozen=True)
class Decision:
    """The bench's decision on one run: whether its estimate counts and, if not, why.

    Attributes
    ----------
    accepted : bool
        The estimate counts in statistics, levels and reports.
    refusal : str or None
        One of :data:`CATEGORIES` when refused.
    detail : str
        One line with the values that decided it ("" when accepted).
    """

    accepted: bool
    refusal: str | None = None
    detail: str = ""

    def __post_init__(self):
        if self.accepted != (self.refusal is None):
            raise ValueError(f"a Decision is accepted exactly when it has no refusal, got "
                             f"accepted={self.accepted}, refusal={self.refusal!r}")
        if self.refusal is not None and self.refusal not in CATEGORIES:
            raise ValueError(f"refusal must be one of {', '.join(CATEGORIES)}, got "
                             f"{self.refusal!r}")

    def __str__(self) -> str:
        return "accepted" if self.accepted else f"refused: {self.refusal}: {self.detail}"


ACCEPTED = Decision(True)


def failure(category: str, detail: str) -> Decision:
    """A run with no estimate to judge: ``identifier_failed`` or ``bug``."""
    if category not in FAILED:
        raise ValueError(f"failure category must be one of {', '.join(FAILED)}, got "
                         f"{category!r}")
    return Decision(False, category, " ".join(str(detail).split()))


def _refused(category, detail) -> Decision:
    return Decision(False, category, detail)


def _g(x) -> str:
    return f"{float(x):.6g}"


def judge(estimate, *, tau_max_s: float, record_s: float, band_rad_s=None) -> Decision:
    """The bench's decision on ``estimate`` (a :class:`bench.identify.Estimate`; module
    docstring for the checks and their order).

    Parameters
    ----------
    estimate : bench.identify.Estimate
        ``theta`` and ``std_theta`` in its form's parameter order (``estimate.form``).
    tau_max_s : float
        The user's upper bound of the delay (``Settings.tau_max_s``).
    record_s : float
        Duration of the record identified, s.
    band_rad_s : (float, float), optional
        The fit band; the estimate's own ``band_rad_s`` by default.

    Returns
    -------
    Decision
    """
    form = forms.get(getattr(estimate, "form", forms.DEFAULT_FORM))
    theta = np.asarray(estimate.theta, dtype=float).ravel()
    std = np.asarray(estimate.std_theta, dtype=float).ravel()
    if theta.shape != (form.n_params,) or std.shape != (form.n_params,):
        raise ValueError(f"estimate of method {estimate.method!r}: theta and std_theta must "
                         f"have the form {form.name!r}'s {form.n_params} parameters "
                         f"({', '.join(form.params)}), got {theta.size} and {std.size}")
    band = tuple(float(b) for b in (band_rad_s or estimate.band_rad_s))
    if not estimate.converged:
        return _refused(IDENTIFIER_FAILED, " ".join(str(estimate.reason).split()))
    bad = [p for p, x in zip(form.params, theta, strict=True) if not np.isfinite(x)]
    if bad:
        return _refused("not_finite", ", ".join(f"{p} {theta[form.params.index(p)]}"
                                                for p in bad))
    return (_stability(form, theta) or _delays(form, theta, record_s)
            or _bounds(form, theta, tau_max_s) or _poles(form, theta, band)
            or _zeros(form, theta) or _std(form, theta, std, tau_max_s) or ACCEPTED)


def _named(form, theta, names) -> str:
    return ", ".join(f"{p} {_g(theta[form.params.index(p)])}" for p in names)


def _stability(form, theta):
    if form.is_stable(theta):
        return None
    _, den = form.polynomials(theta)
    roots = ", ".join(f"{complex(r):.4g}" for r in np.roots(den))
    return _refused("unstable", f"denominator {' '.join(_g(c) for c in den)} has a root in "
                                f"the right half plane or D(0) <= 0 (roots {roots})")


def _delays(form, theta, record_s):
    long = [d for d, i in zip(form.delays, form.delay_index, strict=True)
            if theta[i] >= record_s]
    if long:
        return _refused("delay_beyond_record",
                        f"{_named(form, theta, long)} s >= record {_g(record_s)} s")
    return None


def _fixed(lo, hi) -> bool:
    return bool(np.isfinite(lo) and np.isfinite(hi) and hi - lo <= BOUND_TOL * max(1.0, abs(lo)))


def _bounds(form, theta, tau_max_s):
    lower, upper = form.bounds(tau_max_s)
    delays = set(form.delay_index)
    hits = []
    for i, (x, lo, hi) in enumerate(zip(theta, lower, upper, strict=True)):
        if _fixed(lo, hi):
            continue
        if i not in delays and np.isfinite(lo) and x - lo <= BOUND_TOL * max(1.0, abs(lo)):
            hits.append(f"{form.params[i]} {_g(x)} at its lower bound {_g(lo)} (within "
                        f"{_g(BOUND_TOL * max(1.0, abs(lo)))})")
        if np.isfinite(hi) and hi - x <= BOUND_TOL * max(1.0, abs(hi)):
            what = "tau_max_s" if i in delays else "its upper bound"
            hits.append(f"{form.params[i]} {_g(x)} at or beyond {what} {_g(hi)}")
    return _refused("on_bound", "; ".join(hits)) if hits else None


def _poles(form, theta, band):
    _, den = form.polynomials(theta)
    mags = np.sort(np.abs(np.roots(den)))
    lo, hi = band[0] / BAND_FACTOR, band[1] * BAND_FACTOR
    if np.all(np.isfinite(mags)) and np.all((mags >= lo) & (mags <= hi)):
        return None
    return _refused("pole_outside_band",
                    f"poles {', '.join(_g(m) for m in mags)} rad/s outside "
                    f"[{_g(lo)}, {_g(hi)}] rad/s (band x/÷ {_g(BAND_FACTOR)})")


def _zeros(form, theta):
    nums, _ = form.polynomials(theta)
    for k in getattr(form, "minimum_phase", ()):
        num = np.trim_zeros(np.asarray(nums[k], dtype=float), "f")
        zeros = np.roots(num) if len(num) > 1 else np.array([])
        if np.any(zeros.real > 0):
            return _refused("non_minimum_phase",
                            f"output {form.outputs[k]}: numerator {' '.join(_g(c) for c in num)}"
                            f" has a zero at {', '.join(f'{complex(z):.4g}' for z in zeros)}")
    return None


def _std(form, theta, std, tau_max_s):
    lower, upper = form.bounds(tau_max_s)
    delays = set(form.delay_index)
    bad = [i for i, s in enumerate(std)
           if not _fixed(lower[i], upper[i]) and not (i in delays and s == 0.0)
           and not (np.isfinite(s) and s > 0)]
    if bad:
        return _refused("bad_standard_error", ", ".join(
            f"std_error {form.params[i]} {std[i]}" for i in bad))
    return None
