"""The LOES a plant "really" has, under a stated matching criterion.

A LOES only approximates a high-order plant, so its parameters depend on the criterion and the
band. Two are computed:

``mil-std-1797a`` (the reference "truth" of the bench): the LOES minimising the MIL-STD-1797A
mismatch cost ``J = 20/n sum[(dG_dB)^2 + 0.01745 (dphi_deg)^2]`` against the plant's frequency
response at ``points`` log-spaced frequencies over ``band_rad_s`` (MIL-STD-1797A appendix A,
4.2.1.2; ``J`` below about 10 is commonly read as a good match, 1797A's guidance). The search is
global: the cost is evaluated on a grid of starting values (damping x frequency x 1/T_theta2 x
delay), and the best dozen are refined by least squares. The delay is bounded at 0, the same
policy as the identifiers'.

``complex-ls``: the LOES minimising ``sum |U(w)|^2 |G_plant - G_loes|^2`` on an identifier's grid,
``U`` the record's input transform; this is what a frequency-domain output-error fit converges to
with perfect data, so the difference from the MIL-STD truth is a property of the approximation,
not of noise.

Other LOES forms (``bench.forms``): the same MIL-STD-1797A criterion, ``J`` summed over the form's
outputs (the simultaneous fit's cost, 1797A App. A), minimised by :func:`form_truth` from
equation-error starts on the plant's exact responses (one per combination of trial delays),
and from a grid of trial denominators with their numerators by linear least squares, the best
refined by least squares within the form's bounds.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from bench import forms, loes

__all__ = ["Truth", "mil_std_truth", "complex_ls_truth", "explicit_truth", "log_grid",
           "form_truth", "fit_truth"]


@dataclass(frozen=True)
class Truth:
    """A reference LOES with the criterion it satisfies and its mismatch cost ``J``."""

    theta: np.ndarray
    criterion: str
    cost: float
    band_rad_s: tuple[float, float]
    extra: dict = field(default_factory=dict)
    form: str = forms.DEFAULT_FORM

    @property
    def params(self) -> dict[str, float]:
        """Parameters and derived quantities of the truth's form by name."""
        return forms.get(self.form).as_dict(self.theta)

    def to_control(self, pade=None) -> loes.DelayedTf:
        """The truth LOES as ``(tf, delay_s)``, as :meth:`bench.identify.Estimate.to_control`."""
        return loes.to_control(self.theta, pade)

    def to_dict(self) -> dict:
        d = {**self.params, "cost": float(self.cost), "criterion": self.criterion,
             "band_rad_s": list(self.band_rad_s)}
        if self.form != forms.DEFAULT_FORM:
            d["form"] = self.form
        d.update(self.extra)
        return d


def log_grid(band_rad_s, points) -> np.ndarray:
    """``points`` log-spaced frequencies over ``band_rad_s``."""
    return np.logspace(np.log10(band_rad_s[0]), np.log10(band_rad_s[1]), points)


def _starts(band):
    lo, hi = band
    for zeta in (0.3, 0.5, 0.7, 0.9, 1.2, 1.6):
        for w in np.geomspace(max(lo * 2, 0.2), min(hi / 1.5, 15.0), 8):
            for inv_t in (0.2 * w, 0.5 * w, 1.0 * w, 2.0 * w):
                for tau in (0.0, 0.05, 0.1, 0.2):
                    yield loes.from_modal(zeta, w, inv_t, tau)


def _fit_mil_std(omega, h, band, keep=12):
    starts = [loes.gain_matched(t, omega, h) for t in _starts(band)]
    costs = np.array([loes.mil_std_cost(t, omega, h) for t in starts])
    best = None
    for i in np.argsort(costs)[:keep]:
        sol = scipy.optimize.least_squares(loes.mil_std_residuals, starts[i], args=(omega, h),
                                           bounds=(loes.LOWER, loes.UPPER),
                                           x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    return best.x, float(best.fun @ best.fun)


def mil_std_truth(frequency_response, band_rad_s=(0.1, 10.0), points=60) -> Truth:
    """The MIL-STD-1797A best-matching LOES of a plant (module docstring).

    Parameters
    ----------
    frequency_response : callable
        ``omega_rad_s -> complex response`` of the plant.
    """
    omega = log_grid(band_rad_s, points)
    h = np.asarray(frequency_response(omega))
    theta, cost = _fit_mil_std(omega, h, band_rad_s)
    return Truth(theta=theta, criterion="mil-std-1797a", cost=cost,
                 band_rad_s=tuple(band_rad_s), extra={"points": points, "grid": "log"})


def complex_ls_truth(frequency_response, omega_rad_s, u, start_theta) -> Truth:
    """The ``|U|^2``-weighted complex least-squares LOES on ``omega_rad_s`` (module docstring).

    ``u`` is the record's input transform on ``omega_rad_s``; ``start_theta`` a nearby LOES.
    """
    h = np.asarray(frequency_response(omega_rad_s))
    theta = _fit_complex_ls(omega_rad_s, h, np.asarray(u), np.asarray(start_theta, dtype=float))
    omega_log = log_grid((omega_rad_s[0], omega_rad_s[-1]), 60)
    cost = loes.mil_std_cost(theta, omega_log, frequency_response(omega_log))
    return Truth(theta=theta, criterion="complex-ls", cost=cost,
                 band_rad_s=(float(omega_rad_s[0]), float(omega_rad_s[-1])),
                 extra={"weight": "|U|^2 on the identifier's grid"})


def _fit_complex_ls(omega, h, u, start):
    """``min sum |U (H - G)|^2`` within the LOES bounds, by the truth's own least squares (never
    an identifier's optimiser: a yardstick must not share code with what it measures)."""

    def resid(theta):
        r = u * (h - loes.response(theta, omega))
        return np.concatenate([r.real, r.imag])

    def jac(theta):
        _, dg = loes.sensitivities(theta, omega)
        j = -u[:, None] * dg
        return np.concatenate([j.real, j.imag])

    start = np.clip(start, loes.LOWER, loes.UPPER)
    sol = scipy.optimize.least_squares(resid, start, jac=jac, bounds=(loes.LOWER, loes.UPPER),
                                       x_scale="jac", xtol=1e-14, ftol=1e-14, gtol=1e-14,
                                       max_nfev=2000)
    return sol.x


def explicit_truth(values: dict, frequency_response=None, band_rad_s=(0.1, 10.0),
                   points=60, form_name: str = forms.DEFAULT_FORM) -> Truth:
    """Truth given by the scenario (``truth.values``, the parameters of form ``form_name`` by
    name); the form's ``J`` computed where the plant is known."""
    form = forms.get(form_name)
    theta = np.array([float(values[k]) for k in form.params])
    cost = float("nan")
    if frequency_response is not None:
        omega = log_grid(band_rad_s, points)
        cost = form.mil_std_cost(theta, omega, frequency_response(omega))
    return Truth(theta=theta, criterion="values", cost=cost, band_rad_s=tuple(band_rad_s),
                 form=form_name)


def fit_truth(form_name: str, frequency_response, band_rad_s=(0.1, 10.0), points=60) -> Truth:
    """The MIL-STD-1797A truth of any form: the pitch form's own global search
    (:func:`mil_std_truth`, whose grid of modal starts is the q form's), every other form's by
    :func:`form_truth`."""
    if form_name == forms.DEFAULT_FORM:
        return mil_std_truth(frequency_response, band_rad_s, points)
    return form_truth(form_name, frequency_response, band_rad_s, points)


_TRIAL_DELAYS_S = (0.0, 0.05, 0.1, 0.2)


def _form_starts(form, omega, h):
    """Equation-error fits of ``form`` to the exact responses ``h`` (input 1), one per
    combination of trial delays, each followed by two Steiglitz-McBride steps."""
    u = np.ones(len(omega), dtype=complex)
    scales = np.sqrt(np.mean(np.abs(h) ** 2, axis=1))
    for taus in itertools.product(_TRIAL_DELAYS_S, repeat=form.n_outputs):
        nums, den, _ = forms.equation_error(form, u, h, omega, taus, scales=scales)
        for _ in range(2):
            nums_n, den_n, _ = forms.equation_error(form, u, h, omega, taus, prefilter=den,
                                                    scales=scales)
            if not np.all(np.isfinite(den_n)):
                break
            nums, den = nums_n, den_n
        theta = form.from_coefficients(nums, den, taus)
        if theta is not None and form.within_bounds(theta):
            yield theta


def _den_grid(form, band):
    """Trial denominators over the band: damping x frequency for a second-order one, a roll
    mode for a first-order one, both for a third-order one."""
    lo, hi = band
    freqs = np.geomspace(max(lo * 2, 0.2), min(hi / 1.5, 15.0), 8)
    quads = [np.array([1.0, 2 * z * w, w * w]) for z in (0.3, 0.5, 0.7, 0.9, 1.2) for w in freqs]
    firsts = [np.array([1.0, w]) for w in freqs]
    if form.den_order == 1:
        return firsts
    if form.den_order == 2:
        return quads
    return [np.convolve(f, q) for f in firsts[::2] for q in quads[::2]]


def _numerator_starts(form, omega, h, band):
    """For each trial denominator and trial delays, every numerator by linear least squares
    of ``N_k e^{-tau_k s} / D`` against ``h_k``, relative to ``|h_k|`` (a start only)."""
    s = 1j * omega
    for den in _den_grid(form, band):
        d = np.polyval(den, s)
        for tau in _TRIAL_DELAYS_S:
            nums = []
            for m, hk in zip(form.num_orders, h, strict=True):
                a = np.column_stack([s ** (m - j) * np.exp(-s * tau) / d / np.abs(hk)
                                     for j in range(m + 1)])
                b = hk / np.abs(hk)
                x, *_ = np.linalg.lstsq(np.concatenate([a.real, a.imag]),
                                        np.concatenate([b.real, b.imag]), rcond=None)
                nums.append(x)
            theta = form.from_coefficients(nums, den, [tau] * form.n_outputs)
            if theta is not None and form.within_bounds(theta):
                yield theta


def form_truth(form_name: str, frequency_response, band_rad_s=(0.1, 10.0), points=60,
               keep=6) -> Truth:
    """The MIL-STD-1797A best-matching LOES of form ``form_name`` (module docstring).

    ``frequency_response`` returns every output's response, shape ``(outputs, n)``.
    """
    form = forms.get(form_name)
    omega = log_grid(band_rad_s, points)
    h = np.atleast_2d(np.asarray(frequency_response(omega)))
    if h.shape[0] != form.n_outputs:
        raise ValueError(f"form {form_name!r} needs {form.n_outputs} output responses, the "
                         f"plant gives {h.shape[0]}")
    lower, upper = form.bounds()
    starts = list(_form_starts(form, omega, h)) + list(_numerator_starts(form, omega, h,
                                                                         band_rad_s))
    if not starts:
        raise ValueError(f"form {form_name!r}: no equation-error start has the form's "
                         "structure on this plant's response")
    costs = [form.mil_std_cost(t, omega, h) for t in starts]
    best = None
    for i in np.argsort(costs)[:keep]:
        sol = scipy.optimize.least_squares(form.mil_std_residuals, np.clip(starts[i], lower,
                                                                            upper),
                                           args=(omega, h), bounds=(lower, upper),
                                           x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    return Truth(theta=best.x, criterion="mil-std-1797a", cost=float(best.fun @ best.fun),
                 band_rad_s=tuple(band_rad_s), extra={"points": points, "grid": "log"},
                 form=form_name)
