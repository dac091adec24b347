"""Flying-qualities verdict of a pitch LOES (MIL-F-8785C numbers as MIL-STD-1797A 4.2.1.2 uses
them), and the LOES mismatch envelopes.

The short-term pitch criteria of MIL-STD-1797A 4.2.1.2 with the numbers of MIL-F-8785C (Table IV
damping, Figures 1-3 CAP / omega_sp, 3.5.3 / Table XIV delay; :mod:`bench.score.boundaries` holds
each number with its source) are applied to an identified LOES
``(b1 s + b0) / (s^2 + a1 s + a0) * exp(-tau_s s)``. Each criterion gets a Level, 1, 2, 3, or 4 for
worse than Level 3, and the overall Level is the worst of them.

Boundary convention: every limit is inclusive, so a value exactly on a limit belongs to the better
Level (``zeta = 0.35`` is Level 1 in Category A, ``tau_s = 0.10`` is Level 1). Where the standard
says "shall exceed" (the Category C Level 3 omega_sp floor) the same inclusive rule is used, so that
one convention holds for every number here.

Sources. MIL-STD-1797A (30 January 1990, reinstated by Notice 3, 2004) states its short-term pitch
requirement in terms of equivalent-system parameters and, for the damping and CAP / omega_sp
boundaries, takes the numbers of MIL-F-8785C (5 November 1980) 3.2.2.1.1 and 3.2.2.1.2. The numbers
below are cited to the MIL-F-8785C paragraph, table or figure they are printed in; the
transcriptions used to check them are in :mod:`bench.score.boundaries`. The omega_sp T_theta2
limits of MIL-STD-1797A Appendix A, whose sources disagree, are a criterion beside the Level
(:class:`bench.score.criteria.OmegaTTheta2Criterion`), as is every plugin criterion; each Level
carries its source and margin (``Verdict.details``).

The LOES-free alternatives of 4.2.1.2, the pitch-attitude bandwidth / phase delay and Gibson's
dropback, are in :mod:`bench.score.bandwidth`; they are reported beside this verdict, not folded
into its Level.
The lateral-directional criteria (roll mode, roll time delay, Dutch roll, spiral) are
:mod:`bench.score.lateral`'s; its roll time delay uses this module's ``_TIME_DELAY_MAX_S``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from bench import loes
from bench.checks import CATEGORIES, CLASSES  # MIL-STD-1797A 1.3.3, MIL-F-8785C 3.1.1
from bench.errors import BenchError
from bench.score import boundaries as bd
from bench.score import criteria as crit

__all__ = [
    "CATEGORIES",
    "CLASSES",
    "REASONS",
    "ALTITUDE_NOTE_M",
    "ENVELOPE_BAND_RAD_S",
    "VerdictInputError",
    "Verdict",
    "verdict",
    "n_alpha_from_airspeed",
    "level_fractions",
    "mismatch_envelopes",
    "within_envelopes",
    "mismatch_cost",
]

# Fixed reason categories of a LOES graded worse than Level 3 without reaching the boundaries:
# its value is kept in ``Verdict.reason_value``, so runs with the same reason group.
REASONS = {
    "unstable": "unstable LOES (zeta < 0 or a0 <= 0)",
    "non_minimum_phase": "non-minimum-phase LOES (1/T_theta2 <= 0)",
}
# MIL-F-8785C Table IV footnote: 20 000 ft (6096 m), above which the Level 3 damping minimum "may
# be reduced ... if approved by the procuring activity".
ALTITUDE_NOTE_M = 20000 * 0.3048
_WORSE_THAN_LEVEL_3 = 4
_LEVELS = (1, 2, 3, _WORSE_THAN_LEVEL_3)
_STANDARD_GRAVITY_M_S2 = 9.80665


class VerdictInputError(BenchError, ValueError):
    """A flying-qualities input breaks a rule: names the argument and the rule."""


# --- The limits: bench.score.boundaries holds every number with its source ------------------
# Short-period damping ratio: MIL-F-8785C 3.2.2.1.2, Table IV (p. 13), used unchanged by
# MIL-STD-1797A 4.2.1.2 for zeta_sp; (min, max) per Level, Level 3 without a maximum. The Table IV
# footnote's reduced Level 3 minimum above 20 000 ft is an explicit option only
# (``level3_damping_min_above_20000ft``), off by default.
_DAMPING_LIMITS: dict[str, dict[int, tuple[float, float]]] = {
    cat: {lv: (low.value, high.value) for lv, (low, high) in rows.items()}
    for cat, rows in bd.DAMPING.items()}


@dataclass(frozen=True)
class _CapBox:
    """One Level's region of an omega_sp versus n/alpha figure (all limits inclusive)."""

    cap_min: float
    cap_max: float
    omega_min_rad_s: float = 0.0
    n_alpha_min_g_per_rad: float = 0.0


# CAP = omega_sp^2 / (n/alpha) with the omega_sp and n/alpha floors: MIL-F-8785C 3.2.2.1.1,
# Figures 1-3 (pp. 14-16); the readings of the drawn floors and their uncertainties are in
# bench.score.boundaries.CAP.
_CAP_LIMITS: dict[str, dict[int, _CapBox]] = {
    table: {lv: _CapBox(*(row[k].value for k in ("cap_min", "cap_max", "omega_min_rad_s",
                                                  "n_alpha_min_g_per_rad")))
            for lv, row in rows.items()}
    for table, rows in bd.CAP.items()}

# Equivalent time delay: MIL-F-8785C 3.5.3 (Level 1 0.10 s, Level 2 0.20 s, Level 3 0.25 s),
# applied by MIL-STD-1797A 4.2.1.2 to the pitch LOES's tau_e.
_TIME_DELAY_MAX_S: dict[int, float] = {lv: v.value for lv, v in bd.TIME_DELAY_MAX.items()}


@dataclass(frozen=True)
class Verdict:
    """MIL-STD-1797A short-term pitch verdict of one LOES.

    Attributes
    ----------
    category : str
        Flight-phase category, ``"A"``, ``"B"`` or ``"C"``.
    level : int
        Overall Level, the worst of ``criteria``: 1, 2, 3, or 4 for worse than Level 3.
    criteria : Mapping[str, int]
        Level per criterion: ``"damping"``, ``"cap"``, ``"time_delay"``.
    zeta, omega_rad_s, tau_s : float
        The inputs the verdict was given (``omega_rad_s`` NaN for ``a0 <= 0``).
    n_alpha_g_per_rad : float or None
        n/alpha used for CAP (None when it could not be formed).
    inv_t_theta2_rad_s : float or None
        1/T_theta2 if given.
    cap : float or None
        Control anticipation parameter omega_sp^2 / (n/alpha), in 1/(g s^2).
    aircraft_class : str or None
        MIL-F-8785C 3.1.1 class (needed for Category C).
    reason : str or None
        A key of :data:`REASONS` when the LOES is unstable or non-minimum-phase (Level 4).
    reason_value : Mapping[str, float]
        The value(s) behind ``reason``, e.g. ``{"zeta": -0.1}``.
    altitude_note_applied : bool
        Whether the Table IV altitude note (reduced Level 3 damping minimum) was used.
    """

    category: str
    level: int
    criteria: Mapping[str, int] = field(hash=False)
    zeta: float
    omega_rad_s: float
    tau_s: float
    n_alpha_g_per_rad: float | None
    inv_t_theta2_rad_s: float | None
    cap: float | None
    aircraft_class: str | None = None
    reason: str | None = None
    reason_value: Mapping[str, float] = field(default_factory=dict, hash=False)
    altitude_note_applied: bool = False
    details: Mapping[str, crit.CriterionResult] = field(default_factory=dict, hash=False)
    flight_phase: str | None = None

    @property
    def governing(self) -> crit.CriterionResult | None:
        """The criterion of the overall Level with the smallest margin (None without details)."""
        at = [r for name, r in self.details.items()
              if name in self.criteria and r.level == self.level and r.margin is not None]
        return min(at, key=lambda r: abs(r.margin)) if at else None

    def conflicts(self) -> list[str]:
        """Criteria beside the overall Level that give another Level (one line each)."""
        return crit.conflicts(self.details, self.level)

    def to_dict(self) -> dict:
        """Return the ``verdict --json`` document of interface v1 (plus the inputs and CAP).

        Returns
        -------
        dict
            ``{"schema_version": 1, "category": ..., "level": ..., "criteria": {...},
            "inputs": {...}, "cap": ..., "class": ..., "reason": ..., "reason_value": ...,
            "altitude_note_applied": ...}``.
        """
        return {
            "schema_version": 1,
            "category": self.category,
            "level": self.level,
            "criteria": dict(self.criteria),
            "inputs": {
                "zeta": self.zeta,
                "omega_rad_s": None if math.isnan(self.omega_rad_s) else self.omega_rad_s,
                "tau_s": self.tau_s,
                "n_alpha_g_per_rad": self.n_alpha_g_per_rad,
                "inv_t_theta2_rad_s": self.inv_t_theta2_rad_s,
            },
            "cap": self.cap,
            "class": self.aircraft_class,
            "reason": self.reason,
            "reason_text": REASONS.get(self.reason) if self.reason else None,
            "reason_value": dict(self.reason_value),
            "altitude_note_applied": self.altitude_note_applied,
            **self.detail_dict(),
        }

    def detail_dict(self) -> dict:
        """``source`` and ``margin`` of the overall Level, ``levels`` (every criterion's Level
        with its source, margin and flips), ``conflicts``, ``boundary_cases``, ``phase``."""
        gov = self.governing
        sources = [r.source for n, r in self.details.items()
                   if n in self.criteria and r.level == self.level]
        if self.reason:
            sources = sources or [REASONS[self.reason]]
        return {
            "source": "; ".join(dict.fromkeys(sources)) or None,
            "margin": gov.margin if gov else None,
            "margin_criterion": gov.name if gov else None,
            "levels": {name: r.to_dict() for name, r in self.details.items()},
            "conflicts": self.conflicts(),
            "boundary_cases": [r.boundary_case for r in self.details.values()
                               if r.boundary_case],
            "phase": crit.phase_text({"category": self.category,
                                      "flight_phase": self.flight_phase}),
        }


def verdict(
    zeta: float,
    omega_rad_s: float,
    tau_s: float,
    n_alpha_g_per_rad: float | None,
    category: str,
    inv_t_theta2_rad_s: float | None = None,
    *,
    aircraft_class: str | None = None,
    altitude_m: float | None = None,
    level3_damping_min_above_20000ft: float | None = None,
    a0: float | None = None,
    detail: bool = True,
    airspeed_m_s: float | None = None,
    flight_phase: str | None = None,
    extra_inputs: Mapping[str, float] | None = None,
    extra_criteria: tuple = (),
) -> Verdict:
    """Judge a pitch LOES against the MIL-STD-1797A short-term pitch criteria.

    Every LOES gets a Level: an unstable (``zeta < 0``, or ``omega_rad_s`` NaN for ``a0 <= 0``)
    or non-minimum-phase (``inv_t_theta2_rad_s <= 0``) LOES is Level 4 overall with
    ``reason`` set; each criterion is still judged where its input exists (4 where not).

    Parameters
    ----------
    zeta : float
        Equivalent short-period damping ratio, finite (NaN allowed with ``omega_rad_s`` NaN).
    omega_rad_s : float
        Equivalent short-period natural frequency, > 0, or NaN for a LOES with ``a0 <= 0``.
    tau_s : float
        Equivalent time delay, >= 0.
    n_alpha_g_per_rad : float or None
        Steady normal acceleration per angle of attack, > 0 (:mod:`bench.score.n_alpha`);
        None only for a non-minimum-phase LOES whose n/alpha was to come from 1/T_theta2.
    category : str
        Flight-phase category, ``"A"``, ``"B"`` or ``"C"`` (required: no default).
    inv_t_theta2_rad_s : float, optional
        1/T_theta2 of the LOES, finite.
    aircraft_class : str, optional
        MIL-F-8785C 3.1.1 class, one of :data:`CLASSES`; required for Category C (Figure 3's
        floors depend on it).
    altitude_m : float, optional
        Altitude of the flight condition, for the Table IV altitude note.
    level3_damping_min_above_20000ft : float, optional
        The reduced Level 3 damping minimum approved by the procuring activity (Table IV note),
        used only above 20 000 ft; default None: not applied.
    a0 : float, optional
        The LOES's a0, kept as ``reason_value`` when ``omega_rad_s`` is NaN.
    detail : bool, optional
        Add every registered criterion's Level with its source, margin and flips
        (``Verdict.details``, :mod:`bench.score.criteria`); False for Monte Carlo loops.
    airspeed_m_s : float, optional
        True airspeed, to state n/alpha flips as 1/T_theta2 = g n_alpha / V.
    flight_phase : str, optional
        MIL-F-8785C 1.5 flight phase (``"PA"``), named beside the category.
    extra_inputs : mapping, optional
        Further inputs for the criteria beside the Level (``omega_bw_rad_s``, ``tau_p_s``).
    extra_criteria : tuple, optional
        Criteria not registered (a user's boundaries file, :mod:`bench.score.user_boundaries`).

    Returns
    -------
    Verdict
        Level per criterion and overall (boundaries inclusive: on a limit is the better Level).

    Raises
    ------
    VerdictInputError
        An argument is missing, not finite, or outside its range.

    Examples
    --------
    >>> v = verdict(0.641, 1.034, 0.0627, 3.125, "A")
    >>> v.level, dict(v.criteria)
    (1, {'damping': 1, 'cap': 1, 'time_delay': 1})
    >>> v = verdict(-0.05, 1.0, 0.05, 3.0, "A")
    >>> v.level, v.reason, dict(v.reason_value)
    (4, 'unstable', {'zeta': -0.05})
    """
    category = _checked_category(category)
    aircraft_class = _checked_class(aircraft_class, category)
    if flight_phase is not None and flight_phase not in bd.FLIGHT_PHASES[category]:
        raise VerdictInputError(
            f"flight_phase must be one of {', '.join(bd.FLIGHT_PHASES[category])} for Category "
            f"{category} (MIL-F-8785C 1.5), got {flight_phase!r}")
    unstable_a0 = isinstance(omega_rad_s, float) and math.isnan(omega_rad_s)
    if not (unstable_a0 and isinstance(zeta, float) and math.isnan(zeta)):  # a0 <= 0: no zeta
        zeta = _checked_number("zeta", zeta, minimum=-math.inf, strict=True)
    if not unstable_a0:
        omega_rad_s = _checked_number("omega_rad_s", omega_rad_s, minimum=0.0, strict=True)
    tau_s = _checked_number("tau_s", tau_s, minimum=0.0, strict=False)
    if inv_t_theta2_rad_s is not None:
        inv_t_theta2_rad_s = _checked_number(
            "inv_t_theta2_rad_s", inv_t_theta2_rad_s, minimum=-math.inf, strict=True
        )
    non_minimum_phase = inv_t_theta2_rad_s is not None and inv_t_theta2_rad_s <= 0.0
    if n_alpha_g_per_rad is not None or not non_minimum_phase:
        n_alpha_g_per_rad = _checked_number(
            "n_alpha_g_per_rad", n_alpha_g_per_rad, minimum=0.0, strict=True
        )
    if altitude_m is not None:
        altitude_m = _checked_number("altitude_m", altitude_m, minimum=-math.inf, strict=True)
    if level3_damping_min_above_20000ft is not None:
        level3_damping_min_above_20000ft = _checked_number(
            "level3_damping_min_above_20000ft", level3_damping_min_above_20000ft,
            minimum=0.0, strict=False)
        if level3_damping_min_above_20000ft > _DAMPING_LIMITS[category][3][0]:
            raise VerdictInputError(
                "level3_damping_min_above_20000ft must not exceed the Table IV minimum "
                f"{_DAMPING_LIMITS[category][3][0]:g}, got {level3_damping_min_above_20000ft!r}")
    note = (level3_damping_min_above_20000ft is not None and altitude_m is not None
            and altitude_m > ALTITUDE_NOTE_M)
    reason, reason_value = None, {}
    if unstable_a0:
        reason, reason_value = "unstable", ({"a0": float(a0)} if a0 is not None else {})
    elif zeta < 0.0:
        reason, reason_value = "unstable", {"zeta": zeta}
    elif non_minimum_phase:
        reason, reason_value = "non_minimum_phase", {"inv_t_theta2_rad_s": inv_t_theta2_rad_s}
    if unstable_a0 or n_alpha_g_per_rad is None:
        cap = None
        cap_level = _WORSE_THAN_LEVEL_3
    else:
        cap = omega_rad_s**2 / n_alpha_g_per_rad
        cap_level = _cap_level(cap, omega_rad_s, n_alpha_g_per_rad,
                               _cap_table(category, aircraft_class))
    criteria = {
        "damping": (_WORSE_THAN_LEVEL_3 if unstable_a0 else _damping_level(
            zeta, category, level3_damping_min_above_20000ft if note else None)),
        "cap": cap_level,
        "time_delay": _time_delay_level(tau_s),
    }
    level = _WORSE_THAN_LEVEL_3 if reason else max(criteria.values())
    details = {}
    if detail:
        inputs = {"zeta": zeta, "omega_rad_s": None if unstable_a0 else omega_rad_s,
                  "tau_s": tau_s, "n_alpha_g_per_rad": n_alpha_g_per_rad,
                  "inv_t_theta2_rad_s": inv_t_theta2_rad_s, "cap": cap, **(extra_inputs or {})}
        condition = {"category": category, "class": aircraft_class, "altitude_m": altitude_m,
                     "airspeed_m_s": airspeed_m_s, "flight_phase": flight_phase,
                     "level3_damping_min": level3_damping_min_above_20000ft if note else None}
        details = crit.evaluate(inputs, condition, extra=tuple(extra_criteria))
    return Verdict(
        category=category,
        level=level,
        criteria=MappingProxyType(criteria),
        zeta=zeta,
        omega_rad_s=math.nan if unstable_a0 else omega_rad_s,
        tau_s=tau_s,
        n_alpha_g_per_rad=n_alpha_g_per_rad,
        inv_t_theta2_rad_s=inv_t_theta2_rad_s,
        cap=cap,
        aircraft_class=aircraft_class,
        reason=reason,
        reason_value=MappingProxyType(reason_value),
        altitude_note_applied=bool(note),
        details=MappingProxyType(details),
        flight_phase=flight_phase,
    )


def n_alpha_from_airspeed(
    airspeed_m_s: float, inv_t_theta2_rad_s: float, g: float = _STANDARD_GRAVITY_M_S2
) -> float:
    """Return n/alpha = V / (g T_theta2) in g/rad.

    The short-period approximation: the flight path lags the pitch attitude by T_theta2, so the
    normal acceleration per angle of attack is V (1/T_theta2) / g.

    Parameters
    ----------
    airspeed_m_s : float
        True airspeed V, > 0.
    inv_t_theta2_rad_s : float
        1/T_theta2 of the pitch LOES (``b0 / b1``), > 0.
    g : float, optional
        Gravitational acceleration, > 0; standard gravity by default.

    Returns
    -------
    float
        n/alpha in g/rad.

    Examples
    --------
    >>> round(n_alpha_from_airspeed(61.3, 0.5), 4)
    3.1254
    """
    airspeed_m_s = _checked_number("airspeed_m_s", airspeed_m_s, minimum=0.0, strict=True)
    inv_t_theta2_rad_s = _checked_number(
        "inv_t_theta2_rad_s", inv_t_theta2_rad_s, minimum=0.0, strict=True
    )
    g = _checked_number("g", g, minimum=0.0, strict=True)
    return airspeed_m_s * inv_t_theta2_rad_s / g


def level_fractions(levels: Iterable[int]) -> dict[int, float]:
    """Return the fraction of runs at each Level 1..4, for Monte Carlo verdict summaries.

    Parameters
    ----------
    levels : iterable of int
        One Level per run, each 1, 2, 3 or 4.

    Returns
    -------
    dict[int, float]
        ``{1: f1, 2: f2, 3: f3, 4: f4}``, summing to 1.

    Raises
    ------
    VerdictInputError
        No levels, or a level outside 1..4.

    Examples
    --------
    >>> level_fractions([1, 1, 2, 4])
    {1: 0.5, 2: 0.25, 3: 0.0, 4: 0.25}
    """
    counts = dict.fromkeys(_LEVELS, 0)
    for level in levels:
        if isinstance(level, bool) or level not in counts:
            raise VerdictInputError(f"levels must each be one of 1, 2, 3, 4, got {level!r}")
        counts[level] += 1
    total = sum(counts.values())
    if total == 0:
        raise VerdictInputError("levels must hold at least one run, got none")
    return {level: count / total for level, count in counts.items()}


# --- Allowable mismatch ("maximum unnoticeable added dynamics") -------------------------------
# MIL-STD-1797A Appendix A, 4.2.1.2 discussion, figure "Envelopes of maximum unnoticeable added
# dynamics" (Hodgkinson's boundaries for the frequency response of the high-order system divided
# by its LOES), as the transfer functions fitted to them and quoted with the standard:
#   gain upper  (3.16 s^2 + 31.61 s + 22.79) / (s^2 + 27.14 s + 1.84)               |.| in dB
#   gain lower  (0.0955 s^2 + 9.92 s + 2.15) / (s^2 + 11.6 s + 4.95)                |.| in dB
#   phase upper (68.89 s^2 + 1100.12 s - 275.22) / (s^2 + 39.94 s + 9.99) e^(0.0059 s)   angle
#   phase lower (475.32 s^2 + 184100 s + 29456.1) / (s^2 + 11.66 s + 0.0389) e^(-0.0072 s) angle
# The envelope is the magnitude in dB of a gain function and the phase angle in degrees of a
# phase function, at s = j omega. C. Regan's LoesBound.m (2006) uses the same functions rounded
# (0.095, 29460, 0.039) and without the two exponential factors; those change the phase bounds by
# 0.0059 omega and 0.0072 omega rad (3.4 and 4.1 deg at 10 rad/s) and are kept here, as the
# form with them is the one quoted from the standard in the system-identification literature;
# neither form was checked against the printed standard.
_ENVELOPE_TFS: dict[str, tuple[tuple[float, ...], tuple[float, ...], float]] = {
    "gain_upper_db": ((3.16, 31.61, 22.79), (1.0, 27.14, 1.84), 0.0),
    "gain_lower_db": ((0.0955, 9.92, 2.15), (1.0, 11.6, 4.95), 0.0),
    "phase_upper_deg": ((68.89, 1100.12, -275.22), (1.0, 39.94, 9.99), 0.0059),
    "phase_lower_deg": ((475.32, 184100.0, 29456.1), (1.0, 11.66, 0.0389), -0.0072),
}

# Where the fitted envelope functions are used: a decade either side of MIL-STD-1797A's 0.1-10
# rad/s equivalent-system matching range. Outside it they are not the figure's boundaries: the
# phase functions approach +/-180 deg below 0.01 rad/s and wrap above ~300-400 rad/s.
ENVELOPE_BAND_RAD_S = (0.01, 100.0)


def mismatch_envelopes(omega_rad_s) -> dict[str, np.ndarray]:
    """Return the MIL-STD-1797A envelopes of maximum unnoticeable added dynamics.

    Parameters
    ----------
    omega_rad_s : array_like
        Frequencies, finite, within :data:`ENVELOPE_BAND_RAD_S` (0.01-100 rad/s).

    Returns
    -------
    dict[str, numpy.ndarray]
        ``gain_upper_db``, ``gain_lower_db``, ``phase_upper_deg``, ``phase_lower_deg``, each of
        the shape of ``omega_rad_s``: the allowed mismatch of the high-order response relative
        to the LOES (HOS / LOES).

    Examples
    --------
    >>> env = mismatch_envelopes([1.0])
    >>> round(float(env["gain_upper_db"][0]), 2), round(float(env["phase_lower_deg"][0]), 2)
    (2.74, -14.07)
    """
    omega = _checked_omega(omega_rad_s)
    low, high = ENVELOPE_BAND_RAD_S
    outside = omega[(omega < low) | (omega > high)]
    if outside.size:
        raise VerdictInputError(
            f"omega_rad_s must be within {low:g}-{high:g} rad/s, where the envelopes are "
            f"defined, got {outside.tolist()}")
    s = 1j * omega
    envelopes = {}
    for name, (num, den, delay_s) in _ENVELOPE_TFS.items():
        response = np.polyval(num, s) / np.polyval(den, s) * np.exp(delay_s * s)
        if name.startswith("gain"):
            envelopes[name] = 20.0 * np.log10(np.abs(response))
        else:
            envelopes[name] = np.degrees(np.angle(response))
    return envelopes


def within_envelopes(omega_rad_s, dgain_db, dphase_deg) -> np.ndarray:
    """Tell, per frequency, whether a mismatch lies inside the MIL-STD-1797A envelopes.

    Parameters
    ----------
    omega_rad_s : array_like
        Frequencies, finite, within :data:`ENVELOPE_BAND_RAD_S`.
    dgain_db : array_like
        Gain of HOS / LOES in dB at ``omega_rad_s``.
    dphase_deg : array_like
        Phase of HOS / LOES in deg at ``omega_rad_s``, in (-180, 180].

    Returns
    -------
    numpy.ndarray of bool
        True where both the gain and the phase mismatch are inside their envelopes (inclusive).

    Examples
    --------
    >>> within_envelopes([1.0, 1.0], [0.0, 3.0], [0.0, 0.0]).tolist()
    [True, False]
    """
    omega = _checked_omega(omega_rad_s)
    dgain = _checked_array("dgain_db", dgain_db, omega.shape)
    dphase = _checked_array("dphase_deg", dphase_deg, omega.shape)
    env = mismatch_envelopes(omega)
    gain_ok = (env["gain_lower_db"] <= dgain) & (dgain <= env["gain_upper_db"])
    phase_ok = (env["phase_lower_deg"] <= dphase) & (dphase <= env["phase_upper_deg"])
    return gain_ok & phase_ok


def mismatch_cost(omega_rad_s, g_hos, g_loes) -> float:
    """Return the MIL-STD-1797A mismatch cost J of a LOES against a high-order response.

    ``J = (20/n) sum[(G_hos - G_loes)^2 + 0.01745 (phi_hos - phi_loes)^2]`` with gains in dB,
    phases in deg and the phase difference wrapped to (-180, 180].

    Parameters
    ----------
    omega_rad_s : array_like
        The n frequencies, finite and > 0.
    g_hos, g_loes : array_like of complex
        Frequency responses of the high-order system and of the LOES at ``omega_rad_s``,
        finite and nonzero.

    Returns
    -------
    float
        The cost J (0 for identical responses).

    Examples
    --------
    >>> g = np.array([1 + 1j, 2 - 1j])
    >>> mismatch_cost([1.0, 2.0], g, g)
    0.0
    """
    omega = _checked_omega(omega_rad_s)
    hos = _checked_response("g_hos", g_hos, omega.shape)
    g_loes = _checked_response("g_loes", g_loes, omega.shape)
    return loes.response_cost(omega, hos, g_loes)


# --- Helpers ---------------------------------------------------------------------------------
def _damping_level(zeta: float, category: str, level3_min: float | None = None) -> int:
    return crit.damping_level(zeta, category, level3_min)


def _cap_table(category: str, aircraft_class: str | None) -> str:
    return crit.cap_table(category, aircraft_class)


def _cap_level(cap: float, omega_rad_s: float, n_alpha_g_per_rad: float, table: str) -> int:
    return crit.cap_level(omega_rad_s, n_alpha_g_per_rad, table)


def _time_delay_level(tau_s: float) -> int:
    return crit.time_delay_level(tau_s)


def _checked_category(category) -> str:
    if category is None:
        raise VerdictInputError("category must be given (A, B or C; no default), got None")
    if not isinstance(category, str) or category not in CATEGORIES:
        raise VerdictInputError(f"category must be one of A, B, C, got {category!r}")
    return category


def _checked_class(aircraft_class, category: str) -> str | None:
    if aircraft_class is None:
        if category == "C":
            raise VerdictInputError(
                "class must be given for Category C (MIL-F-8785C Figure 3's floors depend on "
                f"it: one of {', '.join(CLASSES)}), got None")
        return None
    if not isinstance(aircraft_class, str) or aircraft_class not in CLASSES:
        raise VerdictInputError(f"class must be one of {', '.join(CLASSES)}, "
                                f"got {aircraft_class!r}")
    return aircraft_class


def _checked_number(name: str, value, *, minimum: float, strict: bool) -> float:
    rule = ("finite" if minimum == -math.inf
            else f"finite and {'>' if strict else '>='} {minimum:g}")
    if value is None:
        raise VerdictInputError(f"{name} must be given ({rule}), got None")
    if isinstance(value, bool):
        raise VerdictInputError(f"{name} must be a number ({rule}), got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise VerdictInputError(f"{name} must be a number ({rule}), got {value!r}") from None
    below = number <= minimum if strict else number < minimum
    if not math.isfinite(number) or below:
        raise VerdictInputError(f"{name} must be {rule}, got {value!r}")
    return number


def _checked_omega(omega_rad_s) -> np.ndarray:
    omega = _as_array("omega_rad_s", omega_rad_s, float)
    if omega.ndim != 1 or omega.size == 0:
        raise VerdictInputError(
            f"omega_rad_s must be a non-empty 1-D array, got shape {omega.shape}"
        )
    if not np.all(np.isfinite(omega) & (omega > 0.0)):
        raise VerdictInputError(f"omega_rad_s must be finite and > 0, got {omega.tolist()}")
    return omega


def _checked_array(name: str, values, shape: tuple[int, ...]) -> np.ndarray:
    array = _as_array(name, values, float)
    if array.shape != shape:
        raise VerdictInputError(
            f"{name} must have the shape of omega_rad_s {shape}, got {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise VerdictInputError(f"{name} must be finite, got {array.tolist()}")
    return array


def _checked_response(name: str, values, shape: tuple[int, ...]) -> np.ndarray:
    response = _as_array(name, values, complex)
    if response.shape != shape:
        raise VerdictInputError(
            f"{name} must have the shape of omega_rad_s {shape}, got {response.shape}"
        )
    if not np.all(np.isfinite(response) & (response != 0)):
        raise VerdictInputError(f"{name} must be finite and nonzero at every frequency")
    return response


def _as_array(name: str, values, dtype: type) -> np.ndarray:
    try:
        return np.atleast_1d(np.asarray(values, dtype=dtype))
    except (TypeError, ValueError):
        kind = "complex" if dtype is complex else "real"
        message = f"{name} must be an array of {kind} numbers, got {values!r}"
        raise VerdictInputError(message) from None
