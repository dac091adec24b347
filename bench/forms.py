"""LOES forms as data: which outputs a form fits, its rational structure, names, bounds, derived
quantities and truth criterion; one definition each, selected by ``[identify] form``.

Every form is ``G_k(s) = N_k(s) / D(s) exp(-tau_k s)`` for its outputs ``k`` from one input: one
denominator ``D`` (monic) shared by all outputs, a numerator ``N_k`` of stated order per output,
and a delay per output. Its parameters are named as a flight-test engineer reads them; the map
``theta -> (N_k, D)`` (:meth:`Form.polynomials`) is polynomial in ``theta``, so its derivatives
are exact by complex step, and for fixed delays the equation ``D Y_k = N_k e^{-tau_k s} U`` is
linear in the coefficients (:func:`equation_error`).

Forms (MIL-STD-1797A Appendix A, 4.2.1.2 and 4.5/4.6 discussions of equivalent systems):

``q``      ``q/Fes = (b1 s + b0) / (s^2 + a1 s + a0) e^{-tau_s s}`` (today's; its rules are
           ``bench.loes``'s).
``nz``     ``nz/Fes = k_n / (s^2 + a1 s + a0) e^{-tau_n_s s}`` (1797A App. A, pitch: nz form).
``q+nz``   both at once, one short-period denominator (1797A App. A: simultaneous q and nz fit,
           ``q/Fes = K_q (s + 1/T_theta2) e^{-tau_q s} / D``, ``nz/Fes = K_n e^{-tau_n s} / D``):
           ``b1, b0, a1, a0, tau_s, k_n, tau_n_s``. The standard's tie between them is the
           shared ``D``; in the short-period approximation ``nz/alpha = k_n / b1`` and
           ``k_n / b0 = V/g`` (nz in g), reported as ``n_alpha_per_rad`` for checking.
``p``      ``p/Fas = l_p e^{-tau_p_s s} / (s + 1/t_r_s)`` (1797A 4.5.1.1 roll mode).
``p-dr``   roll with the Dutch roll dipole, ``p/Fas = l_p (s^2 + 2 zeta_phi omega_phi s +
           omega_phi^2) e^{-tau_p_s s} / ((s + 1/t_r_s)(s^2 + 2 zeta_d omega_d s + omega_d^2))``
           (1797A 4.5/4.6 App. A lateral equivalent system, spiral left out: a record of a few
           tens of seconds does not determine it).
``beta``   ``beta/Frp = (b1_beta s + b0_beta) e^{-tau_beta_s s} / (s^2 + 2 zeta_d omega_d s +
           omega_d^2)`` (1797A 4.6.1 Dutch roll from rudder, second order).
``lateral`` p and beta from one input with one lateral denominator ``(s + 1/t_r_s)(s^2 + 2
           zeta_d omega_d s + omega_d^2)``: the p numerator of ``p-dr``, ``beta`` numerator
           ``b2_beta s^2 + b1_beta s + b0_beta``, delays ``tau_p_s``, ``tau_beta_s`` (as SIDPAC's
           ``flattf``, Klein & Morelli 2006 ch. 9, one input of its two).

Truth criterion of every form: MIL-STD-1797A's mismatch ``J`` (``bench.loes.response_cost``)
summed over the form's outputs, the simultaneous fit's cost (1797A App. A).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bench import loes

__all__ = ["Form", "Quantity", "FORMS", "DEFAULT_FORM", "NAMES", "QUANTITIES", "get", "of",
           "form_problem", "equation_error", "TRUTH_CRITERION"]

DEFAULT_FORM = "q"
TRUTH_CRITERION = "mil-std-1797a"
_INF = np.inf
_CS_STEP = 1e-30  # complex-step derivative: exact to rounding for a polynomial map


@dataclass(frozen=True)
class Quantity:
    """One quantity a form scores: what statistics, the gate, reports, ``tune`` and ``export``
    loop over (the documented scored quantities of each form).

    ``name`` is its result key (a parameter or a derived quantity of the form); its truth is the
    truth LOES's value of the same key (``bench.score.truth``); ``crlb`` says whether
    ``bench.score.crlb`` bounds it; ``criteria`` names the flying-qualities criteria that read
    it; ``headline`` marks the quantities of the form's summary tables and ``tune``'s objective
    (the q form's: the seed paper's Table 2 zeta, omega, tau).
    """

    name: str          # "omega_rad_s"
    short: str         # "omega"
    unit: str          # unit of the stored value ("" for none)
    shown_unit: str    # unit a table shows it in
    scale: float       # stored value x scale = shown value
    digits: int        # decimals a table shows
    derived: str       # how it follows from the parameters, in words
    crlb: bool = False
    criteria: tuple[str, ...] = ()
    headline: bool = True

    @property
    def label(self) -> str:
        """``"omega (rad/s)"``: the short name with the shown unit."""
        return f"{self.short} ({self.shown_unit})" if self.shown_unit else self.short


@dataclass(frozen=True)
class Form:
    """One LOES form (module docstring): its data and the algebra every caller shares.

    Attributes
    ----------
    name, description, source : str
        The form's name (``[identify] form``), one line, and its citation.
    outputs : tuple of str
        The outputs it needs, in order (default names; ``[plant] outputs`` may rename them).
    params : tuple of str
        Parameter names of ``theta`` (JSON, CSV, reports).
    lower, upper : tuple of float
        Bounds of every fit (truth and identifiers alike).
    num_orders : tuple of int
        Numerator order per output; ``den_order`` that of the shared monic denominator.
    delays : tuple of str
        The delay parameter of each output.
    derived_names : tuple of str
        Names of :meth:`derived`.
    scored : tuple of Quantity
        What a study of the form scores, in report order (:class:`Quantity`).
    """

    name: str
    description: str
    source: str
    outputs: tuple[str, ...]
    params: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    num_orders: tuple[int, ...]
    den_order: int
    delays: tuple[str, ...]
    derived_names: tuple[str, ...]
    _polys: Callable
    _from_coeffs: Callable
    _derived: Callable
    scored: tuple[Quantity, ...] = ()
    truth_criterion: str = TRUTH_CRITERION
    _derived_std: Callable | None = None  # analytic propagation where the form has one
    _residuals: Callable | None = None    # the single-output J residuals where a module owns them
    parts: tuple[str, ...] = ()           # one single-output form per output, where composable
    _compose: Callable | None = None      # theta of the parts' thetas -> this form's theta
    minimum_phase: tuple[int, ...] = ()
    """Outputs whose numerator has no zero in the right half plane (a sign condition the
    bench's acceptance checks, ``bench.score.acceptance``): the q numerator's ``1/T_theta2 =
    b0 / b1 > 0`` (MIL-STD-1797A 4.2.1.2)."""

    def compose(self, part_thetas) -> np.ndarray | None:
        """This form's ``theta`` from fits of its :attr:`parts` (one per output), a start for
        its joint fit; None for a form without parts or parts without the structure."""
        if self._compose is None or any(t is None for t in part_thetas):
            return None
        return np.asarray(self._compose(*[np.asarray(t, dtype=float) for t in part_thetas]),
                          dtype=float)

    @property
    def scored_names(self) -> tuple[str, ...]:
        """Result keys of :attr:`scored`, in order."""
        return tuple(q.name for q in self.scored)

    @property
    def has_crlb(self) -> bool:
        """Whether the bench bounds the form's quantities (``bench.score.crlb``, the q form's)."""
        return any(q.crlb for q in self.scored)

    @property
    def headline_names(self) -> tuple[str, ...]:
        """Result keys of the headline quantities (:attr:`Quantity.headline`)."""
        return tuple(q.name for q in self.scored if q.headline)

    def quantity(self, name: str) -> Quantity:
        """The scored quantity ``name`` (``KeyError`` if the form does not score it)."""
        for q in self.scored:
            if q.name == name:
                return q
        raise KeyError(f"form {self.name!r} scores {', '.join(self.scored_names)}, not {name!r}")

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def delay_index(self) -> tuple[int, ...]:
        """Index in ``theta`` of each output's delay."""
        return tuple(self.params.index(d) for d in self.delays)

    def bounds(self, tau_max_s=None) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)``, the delays at most ``tau_max_s`` where given."""
        upper = np.array(self.upper, dtype=float)
        if tau_max_s is not None:
            upper[list(self.delay_index)] = float(tau_max_s)
        return np.array(self.lower, dtype=float), upper

    def polynomials(self, theta) -> tuple[list[np.ndarray], np.ndarray]:
        """``([N_k], D)``: numerators and the monic denominator, highest power first."""
        nums, den = self._polys(theta)
        return [np.atleast_1d(n) for n in nums], np.atleast_1d(den)

    def response(self, theta, omega_rad_s) -> np.ndarray:
        """Complex response of every output, shape ``(outputs, n)``."""
        theta = np.asarray(theta, dtype=float)
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        nums, den = self.polynomials(theta)
        d = np.polyval(den, s)
        return np.array([np.polyval(n, s) / d * np.exp(-s * theta[i])
                         for n, i in zip(nums, self.delay_index, strict=True)])

    def sensitivities(self, theta, omega_rad_s) -> tuple[np.ndarray, np.ndarray]:
        """``(G, dG/dtheta)``: shapes ``(outputs, n)`` and ``(outputs, n, params)``."""
        theta = np.asarray(theta, dtype=float)
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        nums, den = self.polynomials(theta)
        dnums, dden = self._coefficient_jacobian(theta)
        d = np.polyval(den, s)
        dd = np.array([np.polyval(c, s) for c in dden.T])           # (params, n)
        g, jac = [], []
        for k, (num, i) in enumerate(zip(nums, self.delay_index, strict=True)):
            delay = np.exp(-s * theta[i])
            nk = np.polyval(num, s)
            gk = nk / d * delay
            dn = np.array([np.polyval(c, s) for c in dnums[k].T])     # (params, n)
            jk = (dn * d - nk * dd) / (d * d) * delay
            jk[i] += -s * gk
            g.append(gk)
            jac.append(jk.T)
        return np.array(g), np.array(jac)

    def _coefficient_jacobian(self, theta):
        """``d(coefficients)/d theta`` by complex step: per numerator ``(order+1, params)``,
        denominator ``(den_order+1, params)``."""
        p = self.n_params
        dnums = [np.zeros((m + 1, p)) for m in self.num_orders]
        dden = np.zeros((self.den_order + 1, p))
        for j in range(p):
            t = theta.astype(complex)
            t[j] += 1j * _CS_STEP
            nums, den = self.polynomials(t)
            for k, n in enumerate(nums):
                dnums[k][:, j] = np.imag(n) / _CS_STEP
            dden[:, j] = np.imag(den) / _CS_STEP
        return dnums, dden

    def from_coefficients(self, nums, den, taus) -> np.ndarray | None:
        """``theta`` of the numerators, monic denominator and per-output delays, or None where
        the coefficients lack the form's structure (e.g. no oscillatory pair)."""
        return self._from_coeffs([np.asarray(n, dtype=float) for n in nums],
                                 np.asarray(den, dtype=float), np.asarray(taus, dtype=float))

    def within_bounds(self, theta) -> bool:
        lo, hi = self.bounds()
        theta = np.asarray(theta, dtype=float)
        return bool(np.all(np.isfinite(theta)) and np.all(theta >= lo) and np.all(theta <= hi))

    def is_stable(self, theta) -> bool:
        """Every root of ``D`` in the closed left half plane, ``D(0) > 0`` (the bench's policy,
        ``bench.loes.is_stable`` for the second-order pitch denominator)."""
        _, den = self.polynomials(np.asarray(theta, dtype=float))
        if not np.all(np.isfinite(den)) or den[-1] <= 0:
            return False
        return bool(np.all(np.roots(den).real <= 1e-12 * max(1.0, float(np.max(np.abs(den))))))

    def derived(self, theta) -> dict[str, float]:
        """The derived quantities by name (NaN where undefined)."""
        return {k: float(v) for k, v in self._derived(np.asarray(theta, dtype=float)).items()}

    def as_dict(self, theta) -> dict[str, float]:
        """Parameters and derived quantities by name (the documented result keys)."""
        out = dict(zip(self.params, (float(x) for x in theta), strict=True))
        out.update(self.derived(theta))
        return out

    def derived_std(self, theta, cov) -> dict[str, float]:
        """Standard errors of :meth:`derived` by first-order propagation of ``cov`` (the form's
        analytic gradients where it has them, else central differences of the derived map)."""
        if self._derived_std is not None:
            return self._derived_std(theta, cov)
        theta = np.asarray(theta, dtype=float)
        cov = np.asarray(cov, dtype=float)
        base = self.derived(theta)
        grads = {k: np.zeros(self.n_params) for k in base}
        for j in range(self.n_params):
            h = 1e-6 * max(abs(theta[j]), 1e-3)
            up, down = theta.copy(), theta.copy()
            up[j] += h
            down[j] -= h
            d_up, d_down = self.derived(up), self.derived(down)
            for k in base:
                grads[k][j] = (d_up[k] - d_down[k]) / (2 * h)
        return {k: (float(np.sqrt(max(g @ cov @ g, 0.0))) if np.all(np.isfinite(g))
                    else float("nan")) for k, g in grads.items()}

    def mil_std_residuals(self, theta, omega_rad_s, h) -> np.ndarray:
        """Residuals whose squared sum is the form's ``J``: each output's MIL-STD-1797A
        residuals (``bench.loes``'s definition), concatenated."""
        if self._residuals is not None:
            return self._residuals(theta, omega_rad_s, h)
        g = self.response(theta, omega_rad_s)
        h = np.atleast_2d(h)
        scale = np.sqrt(20.0 / len(omega_rad_s))
        parts = []
        for gk, hk in zip(g, h, strict=True):
            dgain, dphase = loes.mismatch_db_deg(gk, hk)
            parts += [scale * dgain, scale * np.sqrt(loes.PHASE_WEIGHT) * dphase]
        return np.concatenate(parts)

    def mil_std_cost(self, theta, omega_rad_s, h) -> float:
        """The form's MIL-STD-1797A ``J``: the sum of its outputs' ``J``."""
        r = self.mil_std_residuals(theta, omega_rad_s, h)
        return float(r @ r)


def _conv(a, b):
    return np.convolve(np.asarray(a), np.asarray(b))


def _quadratic(zeta, omega):
    return np.array([1.0, 2.0 * zeta * omega, omega * omega])


def _modal(c1, c0):
    """``(zeta, omega)`` of ``s^2 + c1 s + c0`` (None unless ``c0 > 0``)."""
    if not c0 > 0:
        return None
    w = float(np.sqrt(c0))
    return c1 / (2.0 * w), w


def _split_cubic(den):
    """``(1/t_r, (zeta_d, omega_d))`` of a monic cubic ``(s + 1/t_r)(s^2 + 2 zeta w s + w^2)``:
    the real root apart from a complex pair, or of three real roots the one farthest from the
    other two; None if that is not a stable mode."""
    roots = np.roots(den)
    real = np.abs(roots.imag) <= 1e-9 * np.maximum(np.abs(roots), 1.0)
    if real.sum() == 1:
        r = roots[real][0].real
        pair = roots[~real]
    else:
        rr = np.sort(roots.real)
        gaps = np.diff(rr)
        r, pair = (rr[0], rr[1:]) if gaps[0] > gaps[1] else (rr[2], rr[:2])
    quad = np.real(np.poly(pair))
    modal = _modal(quad[1], quad[2])
    if modal is None or not -r > 0:
        return None
    return float(-r), modal


def _pitch_derived(theta):
    return loes.derived(theta[:5])


def _nz_derived(theta):
    _, a1, a0, _ = theta
    return {k: v for k, v in loes.derived([1.0, 0.0, a1, a0, 0.0]).items()
            if k in ("zeta", "omega_rad_s")}


def _q_nz_derived(theta):
    out = loes.derived(theta[:5])
    out["n_alpha_per_rad"] = theta[5] / theta[0] if theta[0] != 0 else float("nan")
    return out


def _dutch_derived(zeta_d, omega_d):
    return {"zeta_d_omega_d_rad_s": zeta_d * omega_d}


def _roll_dr_derived(theta):
    out = _dutch_derived(theta[5], theta[6])
    out["omega_phi_over_omega_d"] = theta[4] / theta[6] if theta[6] != 0 else float("nan")
    return out


def _from_pitch(nums, den, taus):
    b1, b0 = (nums[0] if len(nums[0]) == 2 else (0.0, nums[0][0]))
    return np.array([b1, b0, den[1], den[2], taus[0]])


def _from_nz(nums, den, taus):
    return np.array([nums[0][-1], den[1], den[2], taus[0]])


def _from_q_nz(nums, den, taus):
    return np.array([nums[0][0], nums[0][1], den[1], den[2], taus[0], nums[1][-1], taus[1]])


def _from_p(nums, den, taus):
    if not den[1] > 0:
        return None
    return np.array([nums[0][-1], 1.0 / den[1], taus[0]])


def _roll_numerator(num):
    """``(l_p, zeta_phi, omega_phi)`` of ``l_p (s^2 + 2 zeta w s + w^2)``."""
    if num[0] == 0:
        return None
    modal = _modal(num[1] / num[0], num[2] / num[0])
    return None if modal is None else (num[0], *modal)


def _from_p_dr(nums, den, taus):
    split, roll = _split_cubic(den), _roll_numerator(nums[0])
    if split is None or roll is None:
        return None
    inv_tr, (zd, wd) = split
    l_p, zphi, wphi = roll
    return np.array([l_p, 1.0 / inv_tr, taus[0], zphi, wphi, zd, wd])


def _from_beta(nums, den, taus):
    modal = _modal(den[1], den[2])
    if modal is None:
        return None
    return np.array([nums[0][0], nums[0][1], *modal, taus[0]])


def _from_lateral(nums, den, taus):
    roll = _from_p_dr(nums[:1], den, taus[:1])
    if roll is None:
        return None
    return np.array([*roll, *nums[1], taus[1]])


def _lateral_from_parts(p, beta):
    """The lateral pair from a first-order roll fit ``(l_p, t_r_s, tau_p_s)`` and a Dutch-roll
    fit ``(b1, b0, zeta_d, omega_d, tau_beta_s)``: the roll numerator's quadratic cancels the
    Dutch roll (no dipole seen in p), the beta numerator takes the roll root,
    ``(b1 s + b0)(s + 1/t_r)``."""
    l_p, t_r, tau_p = p
    b1, b0, zeta_d, omega_d, tau_beta = beta
    return [l_p, t_r, tau_p, zeta_d, omega_d, zeta_d, omega_d, b1, b0 + b1 / t_r, b0 / t_r,
            tau_beta]


def _roll_polys(t):
    l_p, t_r, _, zphi, wphi, zd, wd = t[:7]
    den = _conv([1.0, 1.0 / t_r], _quadratic(zd, wd))
    return l_p * _quadratic(zphi, wphi), den


_FREE, _DELAY, _POS, _NONNEG = (-_INF, _INF), (0.0, _INF), (1e-9, _INF), (0.0, _INF)
# per parameter name: (lower, upper); the pitch ones are bench.loes's
_BOUNDS = {
    **{name: (float(lo), float(hi)) for name, lo, hi in zip(loes.PARAMS, loes.LOWER, loes.UPPER,
                                                            strict=True)},
    "k_n": _FREE, "tau_n_s": _DELAY,
    "l_p": _FREE, "t_r_s": (1e-6, _INF), "tau_p_s": _DELAY,
    "zeta_phi": _FREE, "omega_phi_rad_s": _POS,
    "zeta_d": _NONNEG, "omega_d_rad_s": _POS,
    "b2_beta": _FREE, "b1_beta": _FREE, "b0_beta": _FREE, "tau_beta_s": _DELAY,
}


def _q(name, short, unit, derived, shown_unit=None, scale=1.0, digits=3, **kw) -> Quantity:
    return Quantity(name, short, unit, unit if shown_unit is None else shown_unit, scale, digits,
                    derived, **kw)


_PITCH_CRITERIA = ("mil-std-1797a 4.2.1.1 (damping)", "mil-std-1797a 4.2.1.2 (CAP)")
_DELAY_CRITERION = ("mil-std-1797a 4.2.1.3 (time delay)",)
_ROLL_CRITERIA = ("mil-f-8785c 3.3.1.2 table VII (roll mode)",)
_DUTCH_CRITERIA = ("mil-f-8785c 3.3.1.1 table VI (Dutch roll)",)
# every quantity any form scores, by result key: one definition, the forms pick theirs
QUANTITIES: dict[str, Quantity] = {q.name: q for q in (
    _q("zeta", "zeta", "", "a1 / (2 sqrt(a0))", crlb=True, criteria=_PITCH_CRITERIA),
    _q("omega_rad_s", "omega", "rad/s", "sqrt(a0)", crlb=True, criteria=_PITCH_CRITERIA),
    _q("tau_s", "tau", "s", "parameter", "ms", 1e3, 1, crlb=True, criteria=_DELAY_CRITERION),
    _q("inv_t_theta2_rad_s", "1/T_theta2", "rad/s", "b0 / b1", crlb=True,
       criteria=("mil-std-1797a 4.2.1.2 (CAP through n/alpha)",), headline=False),
    _q("tau_n_s", "tau_n", "s", "parameter", "ms", 1e3, 1),
    _q("k_n", "k_n", "", "parameter", digits=4),
    _q("n_alpha_per_rad", "n/alpha", "1/rad", "k_n / b1", digits=2,
       criteria=("mil-std-1797a 4.2.1.2 (CAP)",)),
    _q("l_p", "L_p", "1/s", "parameter (roll gain)", digits=3),
    _q("t_r_s", "T_R", "s", "parameter (roll-mode time constant)", digits=3,
       criteria=_ROLL_CRITERIA),
    _q("tau_p_s", "tau_p", "s", "parameter", "ms", 1e3, 1,
       criteria=("mil-f-8785c 3.5.3 (roll time delay)",)),
    _q("zeta_d", "zeta_d", "", "parameter", criteria=_DUTCH_CRITERIA),
    _q("omega_d_rad_s", "omega_d", "rad/s", "parameter", criteria=_DUTCH_CRITERIA),
    _q("zeta_d_omega_d_rad_s", "zeta_d omega_d", "rad/s", "zeta_d x omega_d",
       criteria=_DUTCH_CRITERIA),
    _q("tau_beta_s", "tau_beta", "s", "parameter", "ms", 1e3, 1),
)}
# what a study of each form scores, in report order (the documented names per form): the
# q form's first three are the seed paper's Table 2
_SCORED = {
    "q": ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s"),
    "nz": ("zeta", "omega_rad_s", "tau_n_s", "k_n"),
    "q+nz": ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s", "n_alpha_per_rad",
             "tau_n_s"),
    "p": ("l_p", "t_r_s", "tau_p_s"),
    "p-dr": ("l_p", "t_r_s", "tau_p_s", "zeta_d", "omega_d_rad_s", "zeta_d_omega_d_rad_s"),
    "beta": ("zeta_d", "omega_d_rad_s", "tau_beta_s", "zeta_d_omega_d_rad_s"),
    "lateral": ("l_p", "t_r_s", "tau_p_s", "zeta_d", "omega_d_rad_s", "zeta_d_omega_d_rad_s",
                "tau_beta_s"),
}


def _form(name, description, source, outputs, params, num_orders, den_order, delays,
          derived_names, polys, from_coeffs, derived, bounded=False, **own) -> Form:
    """One form; ``bounded``: ``bench.score.crlb`` bounds its quantities (the q form's
    sensitivities are the ones it simulates)."""
    lower, upper = zip(*(_BOUNDS[p] for p in params), strict=True)
    scored = tuple(dataclasses.replace(QUANTITIES[k], crlb=QUANTITIES[k].crlb and bounded)
                   for k in _SCORED[name])
    return Form(name=name, description=description, source=source, outputs=outputs,
                params=params, lower=lower, upper=upper, num_orders=num_orders,
                den_order=den_order, delays=delays, derived_names=derived_names, _polys=polys,
                _from_coeffs=from_coeffs, _derived=derived, scored=scored, **own)


_ROLL_PARAMS = ("l_p", "t_r_s", "tau_p_s", "zeta_phi", "omega_phi_rad_s", "zeta_d",
                "omega_d_rad_s")
_APP_A = "MIL-STD-1797A Appendix A"

FORMS: dict[str, Form] = {f.name: f for f in (
    _form("q", "pitch rate: (b1 s + b0) / (s^2 + a1 s + a0) e^(-tau_s s)",
          f"{_APP_A}, 4.2.1.2 (q/Fes); seed paper eq. 1", ("q",), loes.PARAMS, (1,), 2,
          ("tau_s",), loes.DERIVED,
          lambda t: ([np.array([t[0], t[1]])], np.array([1.0, t[2], t[3]])),
          _from_pitch, _pitch_derived, bounded=True, _derived_std=loes.derived_std,
          _residuals=lambda t, w, h: loes.mil_std_residuals(t, w, np.ravel(h)),
          minimum_phase=(0,)),
    _form("nz", "normal acceleration: k_n / (s^2 + a1 s + a0) e^(-tau_n_s s)",
          f"{_APP_A}, 4.2.1.2 (nz/Fes)", ("nz",), ("k_n", "a1", "a0", "tau_n_s"), (0,), 2,
          ("tau_n_s",), ("zeta", "omega_rad_s"),
          lambda t: ([np.array([t[0]])], np.array([1.0, t[1], t[2]])),
          _from_nz, _nz_derived),
    _form("q+nz", "pitch rate and normal acceleration at once, one short-period denominator",
          f"{_APP_A}, 4.2.1.2 (simultaneous q/Fes and nz/Fes fit)", ("q", "nz"),
          (*loes.PARAMS, "k_n", "tau_n_s"), (1, 0), 2, ("tau_s", "tau_n_s"),
          (*loes.DERIVED, "n_alpha_per_rad"),
          lambda t: ([np.array([t[0], t[1]]), np.array([t[5]])],
                     np.array([1.0, t[2], t[3]])),
          _from_q_nz, _q_nz_derived, minimum_phase=(0,)),
    _form("p", "roll rate, first order: l_p / (s + 1/t_r_s) e^(-tau_p_s s)",
          "MIL-STD-1797A 4.5.1.1 (roll mode), 4.5.1.5 (roll time delay)", ("p",),
          ("l_p", "t_r_s", "tau_p_s"), (0,), 1, ("tau_p_s",), (),
          lambda t: ([np.array([t[0]])], np.array([1.0, 1.0 / t[1]])),
          _from_p, lambda t: {}),
    _form("p-dr", "roll rate with the Dutch roll dipole: l_p (s^2 + 2 zeta_phi omega_phi s + "
          "omega_phi^2) / ((s + 1/t_r_s)(s^2 + 2 zeta_d omega_d s + omega_d^2))",
          f"{_APP_A}, 4.5 and 4.6 (lateral-directional equivalent system, spiral omitted)",
          ("p",), _ROLL_PARAMS, (2,), 3, ("tau_p_s",),
          ("zeta_d_omega_d_rad_s", "omega_phi_over_omega_d"),
          lambda t: ([_roll_polys(t)[0]], _roll_polys(t)[1]),
          _from_p_dr, _roll_dr_derived),
    _form("beta", "sideslip from rudder: (b1_beta s + b0_beta) / (s^2 + 2 zeta_d omega_d s + "
          "omega_d^2) e^(-tau_beta_s s)",
          "MIL-STD-1797A 4.6.1.1 (Dutch roll frequency and damping), Appendix A", ("beta",),
          ("b1_beta", "b0_beta", "zeta_d", "omega_d_rad_s", "tau_beta_s"), (1,), 2,
          ("tau_beta_s",), ("zeta_d_omega_d_rad_s",),
          lambda t: ([np.array([t[0], t[1]])], _quadratic(t[2], t[3])),
          _from_beta, lambda t: _dutch_derived(t[2], t[3])),
    _form("lateral", "roll rate and sideslip at once from one input, one lateral denominator "
          "(s + 1/t_r_s)(s^2 + 2 zeta_d omega_d s + omega_d^2)",
          f"{_APP_A}, 4.5 and 4.6; NASA SIDPAC flattf (Klein & Morelli 2006, ch. 9)",
          ("p", "beta"), (*_ROLL_PARAMS, "b2_beta", "b1_beta", "b0_beta", "tau_beta_s"),
          (2, 2), 3, ("tau_p_s", "tau_beta_s"),
          ("zeta_d_omega_d_rad_s", "omega_phi_over_omega_d"),
          lambda t: ([_roll_polys(t)[0], np.array([t[7], t[8], t[9]])], _roll_polys(t)[1]),
          _from_lateral, _roll_dr_derived, parts=("p", "beta"), _compose=_lateral_from_parts),
)}
NAMES = tuple(FORMS)


def form_problem(name, n_outputs=None) -> str | None:
    """The rule ``name`` (and, where given, an output count) breaks, or None."""
    from bench.checks import did_you_mean

    if name not in FORMS:
        return (f"unknown form {name!r}{did_you_mean(name, FORMS)}; the forms are "
                f"{', '.join(FORMS)}")
    form = FORMS[name]
    if n_outputs is not None and n_outputs != form.n_outputs:
        return (f"form {name!r} needs {form.n_outputs} output(s) ({', '.join(form.outputs)}), "
                f"got {n_outputs}")
    return None


def of(doc) -> Form:
    """The form a result, truth or estimate document names (``"form"``; the q form where it
    names none, as interface v1's documents do)."""
    return get((doc or {}).get("form") or DEFAULT_FORM)


def get(name: str) -> Form:
    """The form called ``name`` (``KeyError`` naming the forms if unknown)."""
    problem = form_problem(name)
    if problem:
        raise KeyError(problem)
    return FORMS[name]


def equation_error(form: Form, u, ys, omega_rad_s, taus, prefilter=None, scales=None):
    """Equation-error coefficients of ``form`` for fixed delays (seed paper eqs. 12-15, any
    rational form): least squares of ``[D(s) Y_k - N_k(s) e^{-tau_k s} U] / P(s)`` over all
    outputs at once, ``D`` monic and shared, ``P = s^n`` (the paper's; ``n`` the denominator
    order) or ``prefilter`` (coefficients, a Steiglitz-McBride step).

    ``scales`` divides each output's equations (its magnitude, so that outputs in different
    units weigh alike). Returns ``(nums, den, residual)``.
    """
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    n, orders = form.den_order, form.num_orders
    pre = s**n if prefilter is None else np.polyval(prefilter, s)
    n_num = sum(m + 1 for m in orders)
    rows, rhs = [], []
    start = 0
    for k, (m, yk) in enumerate(zip(orders, ys, strict=True)):
        scale = 1.0 if scales is None else float(scales[k])
        a = np.zeros((len(s), n_num + n), dtype=complex)
        delay = np.exp(-s * taus[k]) * u
        for j in range(m + 1):
            a[:, start + j] = delay * s ** (m - j)
        for i in range(n):
            a[:, n_num + i] = -yk * s ** (n - 1 - i)
        rows.append(a / (pre * scale)[:, None])
        rhs.append(yk * s**n / (pre * scale))
        start += m + 1
    a, b = np.concatenate(rows), np.concatenate(rhs)
    a_r, b_r = np.concatenate([a.real, a.imag]), np.concatenate([b.real, b.imag])
    col = np.linalg.norm(a_r, axis=0)
    col[col == 0] = 1.0
    x, *_ = np.linalg.lstsq(a_r / col, b_r, rcond=None)
    x = x / col
    resid = float(np.sum((a_r @ x - b_r) ** 2))
    nums, start = [], 0
    for m in orders:
        nums.append(x[start:start + m + 1])
        start += m + 1
    return nums, np.concatenate([[1.0], x[n_num:]]), resid
