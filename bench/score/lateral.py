"""Lateral-directional flying-qualities verdict: roll mode, roll time delay, Dutch roll, spiral.

The lateral-directional equivalent-system parameters of MIL-STD-1797A (4.5.1 roll response,
4.6.1 Dutch roll) are judged against the numbers MIL-F-8785C (5 November 1980) prints for them:
3.3.1.1 Table VI (Dutch roll), 3.3.1.2 Table VII (roll mode), 3.3.1.3 Table VIII (spiral),
3.3.1.4 (coupled roll-spiral oscillation); the roll time delay (MIL-STD-1797A 4.5.1.5) against
3.5.3 (the same 0.10 / 0.20 / 0.25 s as the pitch axis,
:mod:`bench.score.verdict`). Each criterion whose input is given gets a Level, 1, 2, 3 or 4 for
worse than Level 3; the overall Level is the worst of them. Class and category are required:
every table is read by both.

Boundary convention (as in :mod:`bench.score.verdict`): every limit is inclusive, so a value
exactly on a limit belongs to the better Level.

Transcriptions used to check the tables: TLmaK0/avl-editor docs/mil-f-8785c.md (Tables VI, VII,
VIII with the page numbers of the printed specification, pp. 22-23); the MIL-F-8785C band tables
of a flying-qualities module in the public code index (same Table VI, VII, VIII values, marked
unverified there). Nelson's textbook tables (3rd-party reprint) differ in Table VIII (Level 2 12 s,
a class split) and in Table VI's Category C Classes II-L / III zeta_d omega_d (0.15): those are
MIL-F-8785B's numbers; the 8785C transcription with page numbers is followed here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from bench.score import boundaries as bd
from bench.score import criteria as crit
from bench.score.verdict import (
    _TIME_DELAY_MAX_S,
    CLASSES,
    VerdictInputError,
    _checked_category,
    _checked_number,
    _time_delay_level,
)

__all__ = ["CRITERIA", "INPUTS", "REASONS", "LateralVerdict", "lateral_verdict", "limits"]

_WORSE_THAN_LEVEL_3 = 4
_LARGE = ("II-L", "III")  # Category C rows "II-L, III" of Tables VI and VII
_SMALL_OR_AGILE = ("I", "IV")  # Category A rows "I, IV"

# Criterion keys of ``LateralVerdict.criteria`` (a criterion without its input is left out).
CRITERIA = ("roll_mode", "roll_time_delay", "dutch_roll_damping", "dutch_roll_frequency",
            "dutch_roll_zeta_omega", "spiral", "roll_spiral")
# Input names: the LOES names of interface v1 ("LOES forms": t_r_s, tau_p_s, zeta_d,
# omega_d_rad_s) plus the spiral's time to double and the Dutch roll's |phi/beta|_d.
INPUTS = ("t_r_s", "tau_p_s", "zeta_d", "omega_d_rad_s", "spiral_t2_s", "phi_beta_ratio",
          "zeta_rs", "omega_rs_rad_s")


# --- Roll mode ---------------------------------------------------------------------------
# MIL-F-8785C 3.3.1.2 Table VII "Maximum roll-mode time constant, seconds" (p. 23), used by
# MIL-STD-1797A 4.5.1.1 for the equivalent T_R. Category A: Classes I, IV 1.0 / 1.4 / 10;
# Classes II, III 1.4 / 3.0 / 10. Category B: all 1.4 / 3.0 / 10. Category C: Classes I, II-C,
# IV 1.0 / 1.4 / 10; Classes II-L, III 1.4 / 3.0 / 10 (Level 3's 10 s spans every row).
def _roll_mode_max_s(category: str, aircraft_class: str) -> tuple[float, float, float]:
    fast = ((category == "A" and aircraft_class in _SMALL_OR_AGILE)
            or (category == "C" and aircraft_class not in _LARGE))
    return (1.0, 1.4, 10.0) if fast else (1.4, 3.0, 10.0)


# --- Dutch roll --------------------------------------------------------------------------
# MIL-F-8785C 3.3.1.1 Table VI "Minimum Dutch roll frequency and damping" (p. 22), used by
# MIL-STD-1797A 4.6.1.1 for the equivalent zeta_d, omega_d. Per Level (min zeta_d,
# min zeta_d omega_d rad/s, min omega_d rad/s):
#   Level 1  A (CO, GA)  IV            0.4   -     1.0   (the combat / ground-attack row)
#            A           I, IV         0.19  0.35  1.0
#            A           II, III       0.19  0.35  0.4
#            B           all           0.08  0.15  0.4
#            C           I, II-C, IV   0.08  0.15  1.0
#            C           II-L, III     0.08  0.10  0.4
#   Level 2  all         all           0.02  0.05  0.4
#   Level 3  all         all           0     -     0.4
# Table VI note *: the governing damping requirement is the one giving the larger zeta_d, except
# that a zeta_d of 0.7 need not be exceeded for Class III (applied to the zeta_d omega_d row).
# Note **: Class III may be excepted from the omega_d minimum with the procuring activity's
# approval (when 3.3.2-3.3.2.4.1, 3.3.5, 3.3.9.4 are met): not applied, it is no table number.
_CLASS_III_ZETA_CAP = 0.7


def _dutch_roll_minima(category: str, aircraft_class: str, combat_or_ground_attack: bool
                       ) -> dict[int, tuple[float, float, float]]:
    if category == "A":
        level1 = ((0.4, 0.0, 1.0) if combat_or_ground_attack and aircraft_class == "IV"
                  else (0.19, 0.35, 1.0 if aircraft_class in _SMALL_OR_AGILE else 0.4))
    elif category == "B":
        level1 = (0.08, 0.15, 0.4)
    else:
        level1 = (0.08, 0.10, 0.4) if aircraft_class in _LARGE else (0.08, 0.15, 1.0)
    return {1: level1, 2: (0.02, 0.05, 0.4), 3: (0.0, 0.0, 0.4)}


# MIL-F-8785C 3.3.1.1: when omega_d^2 |phi/beta|_d exceeds 20 (rad/s)^2 the zeta_d omega_d
# minimum rises by k (omega_d^2 |phi/beta|_d - 20), k = 0.014 / 0.009 / 0.005 for Levels 1-3.
_PHI_BETA_THRESHOLD = 20.0
_PHI_BETA_SLOPE = {1: 0.014, 2: 0.009, 3: 0.005}

# --- Spiral --------------------------------------------------------------------------------
# MIL-F-8785C 3.3.1.3 Table VIII "Spiral stability - minimum time to double amplitude" (p. 23),
# MIL-STD-1797A 4.5.1.2: after a bank disturbance of up to 20 deg, Categories A and C 12 / 8 /
# 4 s, Category B 20 / 8 / 4 s. A stable spiral (time to double infinite) meets every Level.
_SPIRAL_T2_MIN_S = {"A": (12.0, 8.0, 4.0), "B": (20.0, 8.0, 4.0), "C": (12.0, 8.0, 4.0)}

# Roll time delay: MIL-STD-1797A 4.5.1.5 (4.5.1.1 roll mode, 4.5.1.2 spiral, 4.5.1.3 coupled
# roll-spiral oscillation, 4.5.1.4 roll oscillations, 4.5.1.5 roll time delay) with MIL-F-8785C
# 3.5.3's allowable response delay, shared with the pitch verdict:
# bench.score.verdict._TIME_DELAY_MAX_S (0.10 / 0.20 / 0.25 s).

# Coupled roll-spiral oscillation: MIL-F-8785C 3.3.1.4 (MIL-STD-1797A 4.5.1.3), zeta_RS omega_RS
# at least 0.5 / 0.3 / 0.15 rad/s for Levels 1 / 2 / 3 (bench.score.boundaries.ROLL_SPIRAL_MIN).
_ROLL_SPIRAL_MIN = {lv: v.value for lv, v in bd.ROLL_SPIRAL_MIN.items()}
# per criterion: the input its margin is measured in, its unit, and whether its limits are maxima
_MARGIN_INPUT = {"roll_mode": ("t_r_s", "s", True), "roll_time_delay": ("tau_p_s", "s", True),
                 "dutch_roll_damping": ("zeta_d", "", False),
                 "dutch_roll_frequency": ("omega_d_rad_s", "rad/s", False),
                 "dutch_roll_zeta_omega": ("zeta_d_omega_d_rad_s", "rad/s", False),
                 "spiral": ("spiral_t2_s", "s", False),
                 "roll_spiral": ("zeta_rs_omega_rs_rad_s", "rad/s", False)}

REASONS = {
    "unstable_roll_mode": "unstable roll mode (t_r_s <= 0)",
}


@dataclass(frozen=True)
class LateralVerdict:
    """Lateral-directional verdict of one LOES.

    Attributes
    ----------
    category, aircraft_class : str
        Flight-phase category and MIL-F-8785C 3.1.1 class the tables were read for.
    level : int
        Overall Level, the worst of ``criteria``: 1, 2, 3, or 4 for worse than Level 3.
    criteria : Mapping[str, int]
        Level per judged criterion (keys of :data:`CRITERIA`).
    inputs : Mapping[str, float]
        The inputs that were given (keys of :data:`INPUTS`).
    limits : Mapping[str, Mapping[int, float]]
        The limit each judged criterion applied per Level (max for roll mode and delay, min
        otherwise), so a reader sees the row of the table that was used.
    reason : str or None
        A key of :data:`REASONS` for an unstable roll mode.
    combat_or_ground_attack : bool
        Whether Table VI's Category A Class IV CO / GA row was used.
    """

    category: str
    aircraft_class: str
    level: int
    criteria: Mapping[str, int] = field(hash=False)
    inputs: Mapping[str, float] = field(hash=False)
    limits: Mapping[str, Mapping[int, float]] = field(hash=False)
    reason: str | None = None
    combat_or_ground_attack: bool = False
    details: Mapping[str, crit.CriterionResult] = field(default_factory=dict, hash=False)

    def to_dict(self) -> dict:
        """The ``verdict --axis lateral --json`` document.

        Returns
        -------
        dict
            ``{"schema_version": 1, "axis": "lateral", "category", "class", "level",
            "criteria", "inputs", "limits", "reason", "reason_text", "combat_or_ground_attack"}``
            (an infinite spiral time to double is written as None: stable).
        """
        inputs = {k: (None if math.isinf(v) else v) for k, v in self.inputs.items()}
        return {
            "schema_version": 1,
            "axis": "lateral",
            "category": self.category,
            "class": self.aircraft_class,
            "level": self.level,
            "criteria": dict(self.criteria),
            "inputs": inputs,
            "limits": {k: {str(lv): v for lv, v in lim.items()} for k, lim in self.limits.items()},
            "reason": self.reason,
            "reason_text": REASONS.get(self.reason) if self.reason else None,
            "combat_or_ground_attack": self.combat_or_ground_attack,
            "source": "; ".join(dict.fromkeys(r.source for r in self.details.values()
                                              if r.level == self.level)) or None,
            "margin": min((r.margin for r in self.details.values()
                           if r.level == self.level and r.margin is not None),
                          key=abs, default=None),
            "levels": {k: r.to_dict() for k, r in self.details.items()},
        }


def limits(category: str, aircraft_class: str, *, omega_d_rad_s: float | None = None,
           phi_beta_ratio: float | None = None, combat_or_ground_attack: bool = False
           ) -> dict[str, dict[int, float]]:
    """The limits per criterion and Level for a class and category.

    Parameters
    ----------
    category : str
        ``"A"``, ``"B"`` or ``"C"``.
    aircraft_class : str
        One of :data:`CLASSES`.
    omega_d_rad_s, phi_beta_ratio : float, optional
        With both, the zeta_d omega_d minimum includes the 3.3.1.1 |phi/beta| increase.
    combat_or_ground_attack : bool
        Category A flight phases CO / GA of a Class IV airplane: Table VI's first row.

    Returns
    -------
    dict
        ``{criterion: {1: limit, 2: limit, 3: limit}}`` for every key of :data:`CRITERIA`.

    Examples
    --------
    >>> limits("A", "IV")["roll_mode"]
    {1: 1.0, 2: 1.4, 3: 10.0}
    """
    category = _checked_category(category)
    aircraft_class = _checked_lateral_class(aircraft_class)
    dutch = _dutch_roll_minima(category, aircraft_class, combat_or_ground_attack)
    rise = dict.fromkeys(_PHI_BETA_SLOPE, 0.0)
    if omega_d_rad_s is not None and phi_beta_ratio is not None:
        excess = omega_d_rad_s**2 * phi_beta_ratio - _PHI_BETA_THRESHOLD
        rise = {lv: k * max(excess, 0.0) for lv, k in _PHI_BETA_SLOPE.items()}
    return {
        "roll_mode": dict(zip((1, 2, 3), _roll_mode_max_s(category, aircraft_class),
                                  strict=True)),
        "roll_time_delay": dict(_TIME_DELAY_MAX_S),
        "dutch_roll_damping": {lv: row[0] for lv, row in dutch.items()},
        "dutch_roll_frequency": {lv: row[2] for lv, row in dutch.items()},
        "dutch_roll_zeta_omega": {lv: row[1] + rise[lv] for lv, row in dutch.items()},
        "spiral": dict(zip((1, 2, 3), _SPIRAL_T2_MIN_S[category], strict=True)),
        "roll_spiral": dict(_ROLL_SPIRAL_MIN),
    }


def lateral_verdict(
    category: str,
    aircraft_class: str,
    *,
    t_r_s: float | None = None,
    tau_p_s: float | None = None,
    zeta_d: float | None = None,
    omega_d_rad_s: float | None = None,
    spiral_t2_s: float | None = None,
    phi_beta_ratio: float | None = None,
    combat_or_ground_attack: bool = False,
    zeta_rs: float | None = None,
    omega_rs_rad_s: float | None = None,
) -> LateralVerdict:
    """Judge a lateral-directional LOES against MIL-F-8785C 3.3.1 / 3.5.3 (MIL-STD-1797A 4.5, 4.6).

    Parameters
    ----------
    category : str
        Flight-phase category ``"A"``, ``"B"`` or ``"C"`` (required: no default).
    aircraft_class : str
        MIL-F-8785C 3.1.1 class, one of :data:`CLASSES` (required: every table depends on it).
    t_r_s : float, optional
        Roll-mode time constant T_R of the ``p`` LOES, finite and nonzero; <= 0 (an unstable
        roll mode) is Level 4 with ``reason``.
    tau_p_s : float, optional
        Equivalent roll time delay, >= 0.
    zeta_d, omega_d_rad_s : float, optional
        Dutch roll damping ratio (finite) and natural frequency (> 0), given together.
    spiral_t2_s : float, optional
        Spiral time to double amplitude, > 0; ``math.inf`` for a stable spiral.
    phi_beta_ratio : float, optional
        |phi/beta|_d of the Dutch roll, >= 0 (raises the zeta_d omega_d minimum above 20).
    combat_or_ground_attack : bool
        Category A CO / GA flight phase of a Class IV airplane (Table VI's first row).
    zeta_rs, omega_rs_rad_s : float, optional
        Damping and frequency of a coupled roll-spiral oscillation (MIL-F-8785C 3.3.1.4), given
        together: judged on zeta_RS omega_RS.

    Returns
    -------
    LateralVerdict
        Level per given criterion and overall (limits inclusive: on a limit is the better Level).

    Raises
    ------
    VerdictInputError
        Class or category missing or unknown, no criterion input, or an input out of range.

    Examples
    --------
    >>> v = lateral_verdict("A", "IV", t_r_s=0.5, tau_p_s=0.05, zeta_d=0.3, omega_d_rad_s=3.0)
    >>> v.level, dict(v.criteria)["roll_mode"], dict(v.criteria)["dutch_roll_zeta_omega"]
    (1, 1, 1)
    """
    category = _checked_category(category)
    aircraft_class = _checked_lateral_class(aircraft_class)
    inputs = _checked_inputs(t_r_s, tau_p_s, zeta_d, omega_d_rad_s, spiral_t2_s, phi_beta_ratio,
                             zeta_rs, omega_rs_rad_s)
    table = limits(category, aircraft_class, omega_d_rad_s=inputs.get("omega_d_rad_s"),
                   phi_beta_ratio=inputs.get("phi_beta_ratio"),
                   combat_or_ground_attack=bool(combat_or_ground_attack))
    criteria: dict[str, int] = {}
    reason = None
    if "t_r_s" in inputs:
        if inputs["t_r_s"] <= 0.0:
            criteria["roll_mode"], reason = _WORSE_THAN_LEVEL_3, "unstable_roll_mode"
        else:
            criteria["roll_mode"] = _at_most(inputs["t_r_s"], table["roll_mode"])
    if "tau_p_s" in inputs:
        criteria["roll_time_delay"] = _time_delay_level(inputs["tau_p_s"])
    if "zeta_d" in inputs:
        zeta, omega = inputs["zeta_d"], inputs["omega_d_rad_s"]
        criteria["dutch_roll_damping"] = _at_least(zeta, table["dutch_roll_damping"])
        criteria["dutch_roll_frequency"] = _at_least(omega, table["dutch_roll_frequency"])
        product = zeta * omega
        if aircraft_class == "III" and zeta >= _CLASS_III_ZETA_CAP:  # Table VI note *
            product = math.inf
        criteria["dutch_roll_zeta_omega"] = _at_least(product, table["dutch_roll_zeta_omega"])
    if "spiral_t2_s" in inputs:
        criteria["spiral"] = _at_least(inputs["spiral_t2_s"], table["spiral"])
    values = {"t_r_s": inputs.get("t_r_s"), "tau_p_s": inputs.get("tau_p_s"),
              "zeta_d": inputs.get("zeta_d"), "omega_d_rad_s": inputs.get("omega_d_rad_s"),
              "spiral_t2_s": inputs.get("spiral_t2_s")}
    if "zeta_d" in inputs:
        values["zeta_d_omega_d_rad_s"] = inputs["zeta_d"] * inputs["omega_d_rad_s"]
    if "zeta_rs" in inputs:
        values["zeta_rs_omega_rs_rad_s"] = inputs["zeta_rs"] * inputs["omega_rs_rad_s"]
        criteria["roll_spiral"] = _at_least(values["zeta_rs_omega_rs_rad_s"],
                                            table["roll_spiral"])
    details = {name: _detail(name, level, values, table[name])
               for name, level in criteria.items()}
    return LateralVerdict(
        category=category,
        aircraft_class=aircraft_class,
        level=max(criteria.values()),
        criteria=MappingProxyType(criteria),
        inputs=MappingProxyType(inputs),
        limits=MappingProxyType({k: MappingProxyType(table[k]) for k in criteria}),
        reason=reason,
        combat_or_ground_attack=bool(combat_or_ground_attack),
        details=MappingProxyType(details),
    )


def _detail(name: str, level: int, values: dict, limits_: Mapping[int, float]
            ) -> crit.CriterionResult:
    """The criterion's Level with its source and margin (:func:`bench.score.criteria.scan`)."""
    key, unit, maxima = _MARGIN_INPUT[name]
    value = values.get(key)
    level_of = ((lambda x: _at_most(x, limits_)) if maxima else (lambda x: _at_least(x, limits_)))
    cands = [(lim, f"{name} {'max' if maxima else 'min'} Level {lv}", 0.0, False)
             for lv, lim in limits_.items()]
    margin, flips = (crit.scan(key, value, unit, level_of, cands)
                     if value is not None and math.isfinite(value) else (None, []))
    return crit.CriterionResult(name, level, bd.LATERAL_SOURCES[name].text(), margin, key, unit,
                                {key: margin}, tuple(flips), None, True, {key: value},
                                note=bd.LATERAL_SOURCES[name].note)


def _at_most(value: float, maxima: Mapping[int, float]) -> int:
    return next((lv for lv, limit in maxima.items() if value <= limit), _WORSE_THAN_LEVEL_3)


def _at_least(value: float, minima: Mapping[int, float]) -> int:
    return next((lv for lv, limit in minima.items() if value >= limit), _WORSE_THAN_LEVEL_3)


def _checked_lateral_class(aircraft_class) -> str:
    if aircraft_class is None:
        raise VerdictInputError(
            "class must be given for a lateral verdict (MIL-F-8785C Tables VI and VII depend on "
            f"it: one of {', '.join(CLASSES)}), got None")
    if not isinstance(aircraft_class, str) or aircraft_class not in CLASSES:
        raise VerdictInputError(f"class must be one of {', '.join(CLASSES)}, "
                                f"got {aircraft_class!r}")
    return aircraft_class


def _checked_inputs(t_r_s, tau_p_s, zeta_d, omega_d_rad_s, spiral_t2_s, phi_beta_ratio,
                    zeta_rs=None, omega_rs_rad_s=None) -> dict[str, float]:
    given = {"t_r_s": t_r_s, "tau_p_s": tau_p_s, "zeta_d": zeta_d,
             "omega_d_rad_s": omega_d_rad_s, "spiral_t2_s": spiral_t2_s, "zeta_rs": zeta_rs}
    if (zeta_rs is None) != (omega_rs_rad_s is None):
        raise VerdictInputError("zeta_rs and omega_rs_rad_s must be given together (the coupled "
                                "roll-spiral oscillation is judged on their product), got one")
    if all(v is None for v in given.values()):
        raise VerdictInputError(
            "a lateral verdict needs at least one of t_r_s, tau_p_s, zeta_d with "
            "omega_d_rad_s, spiral_t2_s, zeta_rs with omega_rs_rad_s, got none")
    if (zeta_d is None) != (omega_d_rad_s is None):
        missing = "omega_d_rad_s" if omega_d_rad_s is None else "zeta_d"
        raise VerdictInputError(f"{missing} must be given with "
                                f"{'zeta_d' if missing == 'omega_d_rad_s' else 'omega_d_rad_s'} "
                                "(the Dutch roll is judged as a pair), got None")
    if phi_beta_ratio is not None and zeta_d is None:
        raise VerdictInputError("phi_beta_ratio must come with zeta_d and omega_d_rad_s, "
                                "got no Dutch roll")
    out: dict[str, float] = {}
    if t_r_s is not None:
        out["t_r_s"] = _checked_number("t_r_s", t_r_s, minimum=-math.inf, strict=True)
        if out["t_r_s"] == 0.0:
            raise VerdictInputError("t_r_s must be finite and nonzero, got 0.0")
    if tau_p_s is not None:
        out["tau_p_s"] = _checked_number("tau_p_s", tau_p_s, minimum=0.0, strict=False)
    if zeta_d is not None:
        out["zeta_d"] = _checked_number("zeta_d", zeta_d, minimum=-math.inf, strict=True)
        out["omega_d_rad_s"] = _checked_number("omega_d_rad_s", omega_d_rad_s, minimum=0.0,
                                               strict=True)
    if spiral_t2_s is not None:
        if isinstance(spiral_t2_s, int | float) and not isinstance(spiral_t2_s, bool) \
                and spiral_t2_s == math.inf:
            out["spiral_t2_s"] = math.inf
        else:
            out["spiral_t2_s"] = _checked_number("spiral_t2_s", spiral_t2_s, minimum=0.0,
                                                 strict=True)
    if zeta_rs is not None:
        out["zeta_rs"] = _checked_number("zeta_rs", zeta_rs, minimum=-math.inf, strict=True)
        out["omega_rs_rad_s"] = _checked_number("omega_rs_rad_s", omega_rs_rad_s, minimum=0.0,
                                                strict=True)
    if phi_beta_ratio is not None:
        out["phi_beta_ratio"] = _checked_number("phi_beta_ratio", phi_beta_ratio, minimum=0.0,
                                                strict=False)
    return out

