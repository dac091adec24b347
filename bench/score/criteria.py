"""Flying-qualities criteria as objects: each Level with its source, its margin and what moves it.

A criterion (:class:`Criterion`) is an object with a ``name``, an ``axis`` (``"pitch"`` or
``"lateral"``), a ``source`` (:class:`bench.score.boundaries.Source`, or a citation string) and
``judge(inputs, condition)`` returning a :class:`CriterionResult` (None when its inputs are not
given). Criteria are found in the entry-point group ``loes_bench.criteria``; the shipped ones are
registered there the same way (``pyproject.toml``), so a criterion of another distribution appears
in ``verdict``, ``identify --category`` and every study's ``fq.json`` and report.

``inputs`` holds the LOES and derived values the bench has for one verdict: ``zeta``,
``omega_rad_s``, ``tau_s``, ``n_alpha_g_per_rad``, ``inv_t_theta2_rad_s``, ``cap``, and, where the
response allows, ``omega_bw_rad_s`` and ``tau_p_s`` (the pitch-attitude bandwidth and phase delay,
:mod:`bench.score.bandwidth`); ``condition`` the flight condition: ``category``, ``class``,
``altitude_m``, ``airspeed_m_s``, ``flight_phase``.

Margin (:func:`scan`): along one input with the others held, the Level is piecewise constant; its
``flips`` are the values where it changes (with the Level on either side). The ``margin`` is the
distance from the input's value to the nearest flip, in the input's unit: positive for a Level
1-3 (how far the value may move before its Level changes), negative for Level 4 (how far it must
move to reach Level 3). A flip on a drawn boundary carries that reading's uncertainty; a value
whose margin is within it is a boundary case (``boundary_case``).

The overall Level of the pitch verdict (``verdict --json`` ``level``, ``criteria``) stays the worst
of ``damping``, ``cap`` and ``time_delay`` (:data:`OVERALL`); every other criterion is reported
beside it (``in_overall`` False) and a disagreement with the overall Level is stated
(:func:`conflicts`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from bench.errors import PluginError
from bench.registry import EntryPointRegistry
from bench.score import boundaries as bd
from bench.score.boundaries import Source

__all__ = ["CRITERIA_GROUP", "REGISTRY", "OVERALL", "WORSE_THAN_LEVEL_3", "Criterion",
           "CriterionResult", "Flip", "scan", "source_text", "check_criterion", "registered",
           "evaluate", "conflicts", "margin_lines",
           "DampingCriterion", "CapCriterion", "TimeDelayCriterion",
           "OmegaTTheta2Criterion", "DAMPING", "CAP", "TIME_DELAY", "OMEGA_T_THETA2",
           "cap_table", "cap_level", "damping_level", "time_delay_level", "phase_text"]

CRITERIA_GROUP = "loes_bench.criteria"
REGISTRY = EntryPointRegistry(CRITERIA_GROUP, "criterion",
                              ("damping", "cap", "time_delay", "omega_t_theta2"))
OVERALL = ("damping", "cap", "time_delay")
WORSE_THAN_LEVEL_3 = 4
_G = 9.80665  # standard gravity, m/s^2 (n/alpha = V / (g T_theta2))
_REL = 1e-9  # relative step either side of a flip, to read the Level on each side


@runtime_checkable
class Criterion(Protocol):
    """What the bench needs of a criterion (shipped or plugin)."""

    name: str
    axis: str
    source: object  # bench.score.boundaries.Source or a citation string

    def judge(self, inputs: Mapping, condition: Mapping) -> CriterionResult | None:
        """The Level of ``inputs`` under ``condition``; None when the inputs are not given."""
        ...


@dataclass(frozen=True)
class Flip:
    """A value of one verdict input at which the Level changes (others held)."""

    input: str
    at: float | str
    unit: str
    below: int | None  # Level just below ``at`` (for a category/class: None)
    above: int | None  # Level just above ``at`` (for a category/class: the Level there)
    boundary: str = ""
    reading_uncertainty: float | None = 0.0
    drawn: bool = False

    def to_dict(self) -> dict:
        return {"input": self.input, "at": self.at, "unit": self.unit, "below": self.below,
                "above": self.above, "boundary": self.boundary,
                "reading_uncertainty": self.reading_uncertainty, "drawn": self.drawn}


@dataclass(frozen=True)
class CriterionResult:
    """One criterion's Level with its source, margin and sensitivity.

    Attributes
    ----------
    name : str
        The criterion (its entry-point name).
    level : int or None
        1, 2, 3, or 4 (worse than Level 3); None where it cannot be graded (``reason``).
    source : str
        Document, edition, section and figure or table of its numbers.
    margin : float or None
        Signed distance to the nearest flip of ``margin_input`` (module docstring).
    margin_input, margin_unit : str
        The input ``margin`` is measured along, and its unit.
    margins : Mapping[str, float]
        The margin along every input scanned (``"n_alpha_g_per_rad"``...).
    flips : tuple of Flip
        Values of the verdict inputs at which the Level changes.
    boundary_case : str or None
        Set when the value lies within a drawn boundary's reading uncertainty (says which).
    in_overall : bool
        Whether it enters the verdict's overall Level.
    values : Mapping[str, float]
        The inputs it was judged on.
    reason, note : str or None
        Why no Level; what a reader must know.
    """

    name: str
    level: int | None
    source: str
    margin: float | None = None
    margin_input: str = ""
    margin_unit: str = ""
    margins: Mapping[str, float] = field(default_factory=dict, hash=False)
    flips: tuple[Flip, ...] = ()
    boundary_case: str | None = None
    in_overall: bool = False
    values: Mapping[str, float] = field(default_factory=dict, hash=False)
    reason: str | None = None
    note: str | None = None

    def to_dict(self) -> dict:
        """JSON-able (infinite values as None)."""
        return {"level": self.level, "source": self.source, "margin": _json(self.margin),
                "margin_input": self.margin_input, "margin_unit": self.margin_unit,
                "margins": {k: _json(v) for k, v in self.margins.items()},
                "flips": [f.to_dict() for f in self.flips],
                "boundary_case": self.boundary_case, "in_overall": self.in_overall,
                "values": {k: _json(v) for k, v in self.values.items()},
                "reason": self.reason, "note": self.note}


def source_text(source) -> str:
    """A criterion's source as one string (a :class:`Source` or a non-empty citation)."""
    if isinstance(source, Source):
        return source.text()
    return source if isinstance(source, str) else ""


def check_criterion(name: str, obj) -> None:
    """Refuse a criterion without ``judge``, an axis or a source (one line naming it).

    Raises
    ------
    bench.errors.PluginError
        ``obj`` lacks ``judge``, its ``axis`` is not pitch or lateral, or its ``source`` names
        no document and section (a Level must say where its numbers come from).
    """
    if not callable(getattr(obj, "judge", None)):
        raise PluginError(f"criterion {name!r}: has no judge(inputs, condition) method")
    if getattr(obj, "axis", None) not in ("pitch", "lateral"):
        raise PluginError(f"criterion {name!r}: axis must be 'pitch' or 'lateral', got "
                          f"{getattr(obj, 'axis', None)!r}")
    src = getattr(obj, "source", None)
    text = source_text(src).strip()
    complete = (isinstance(src, Source) and bool(src.document.strip() and src.section.strip())
                or (not isinstance(src, Source) and len(text) >= 8))
    if not complete:
        raise PluginError(f"criterion {name!r}: source must name the document and section its "
                          f"numbers come from, got {src!r}")


def registered(axis: str = "pitch") -> dict[str, Criterion]:
    """The loaded criteria of ``axis`` from :data:`REGISTRY` (each checked), by name.

    The shipped ``damping``, ``cap`` and ``time_delay`` are taken from this module when the
    entry points are not installed, so the overall Level never depends on discovery.
    """
    out: dict[str, Criterion] = {}
    for name in REGISTRY:
        obj = REGISTRY.load(name)
        check_criterion(name, obj)
        if obj.axis == axis:
            out[name] = obj
    if axis == "pitch":
        for shipped in (DAMPING, CAP, TIME_DELAY, OMEGA_T_THETA2):
            out.setdefault(shipped.name, shipped)
    return out


def evaluate(inputs: Mapping, condition: Mapping, axis: str = "pitch",
             extra: tuple = ()) -> dict[str, CriterionResult]:
    """Every registered criterion of ``axis`` (and ``extra``, e.g. a user's boundaries file) on
    one verdict's inputs; criteria whose inputs are absent are left out."""
    out: dict[str, CriterionResult] = {}
    for name, crit in {**registered(axis), **{c.name: c for c in extra}}.items():
        result = crit.judge(inputs, condition)
        if result is not None:
            out[name] = result
    return out


def conflicts(results: Mapping[str, CriterionResult], level: int | None) -> list[str]:
    """One line per criterion beside the overall Level whose Level differs from it."""
    out = []
    for name, r in results.items():
        if r.in_overall or r.level is None or level is None or r.level == level:
            continue
        out.append(f"{name} says Level {r.level} where the LOES verdict says Level {level} "
                   f"({r.source})")
    return out


def margin_lines(levels: Mapping[str, dict], names: tuple[str, ...] | None = None) -> list[str]:
    """One line per criterion and scanned input: the Level, its margin with the others held,
    the nearest boundary (with a drawn line's reading uncertainty) and the Level beyond it.

    ``levels`` is the ``levels`` dict of a verdict document (:meth:`CriterionResult.to_dict`).
    """
    out = []
    for name, r in levels.items():
        if (names and name not in names) or r.get("level") is None:
            continue
        values = r.get("values") or {}
        inputs = [*(r.get("margins") or {})]
        inputs += [k for k in ("inv_t_theta2_rad_s",) if k in values and k not in inputs]
        for key in inputs:
            flips = [f for f in r.get("flips") or [] if f["input"] == key]
            value = values.get(key)
            if not flips or not isinstance(value, int | float):
                continue
            f = min(flips, key=lambda f: abs(f["at"] - value))
            margin = (r.get("margins") or {}).get(key)
            if margin is None:
                margin = abs(value - f["at"]) * (1 if r["level"] != WORSE_THAN_LEVEL_3 else -1)
            beyond, side = (f["below"], "<") if value > f["at"] else (f["above"], ">")
            unc = f.get("reading_uncertainty")
            drawn = ("" if not f.get("drawn") else
                     ", a reading of a drawn line (uncertainty unknown: one reading)"
                     if unc is None else f", a reading of a drawn line +- {unc:.3g}")
            held = "the others held" if key != "inv_t_theta2_rad_s" else (
                "as n/alpha = V / (g T_theta2)")
            unit = f" {f['unit']}" if f["unit"] else ""
            out.append(f"{name} Level {r['level']} [{r['source']}]: margin {margin:+.3g}{unit} "
                       f"in {key} = {value:.4g} ({held}); nearest boundary {f['boundary']} at "
                       f"{f['at']:.4g}{drawn}; Level {beyond} at {key} {side} {f['at']:.4g}")
    return out


def phase_text(condition: Mapping) -> str:
    """``"Category C (terminal: TO, CT, PA, WO, L)"`` or with the flight phase given."""
    cat = condition.get("category")
    phase = condition.get("flight_phase")
    if phase:
        return f"Category {cat}, flight phase {phase} (MIL-F-8785C 1.5)"
    phases = ", ".join(bd.FLIGHT_PHASES.get(cat, ()))
    return f"Category {cat} (flight phases {phases}; MIL-F-8785C 1.5)"


# --- the margin machinery ----------------------------------------------------------------------
def scan(name: str, value: float, unit: str, level_of: Callable[[float], int | None],
         candidates: list[tuple[float, str, float | None, bool]]) -> tuple[float | None,
                                                                            list[Flip]]:
    """Flips of ``level_of`` among ``candidates`` and the margin of ``value`` (module text).

    Parameters
    ----------
    name, unit : str
        The input scanned and its unit.
    value : float
        Its value in the verdict.
    level_of : callable
        Level as a function of the input (others held).
    candidates : list of (at, boundary text, reading uncertainty, drawn)
        Where the Level may change; only those where it does become flips.

    Returns
    -------
    (margin, flips)
        ``margin`` None when no candidate flips.
    """
    flips = []
    for at, text, unc, drawn in candidates:
        if not (isinstance(at, float | int) and math.isfinite(at) and at > 0):
            continue
        step = max(abs(at) * _REL, 1e-12)
        below, above = level_of(at - step), level_of(at + step)
        if below != above:
            flips.append(Flip(name, float(at), unit, below, above, text, unc, drawn))
    flips = sorted({(f.at, f.below): f for f in flips}.values(), key=lambda f: f.at)
    if not flips or not math.isfinite(value):
        return None, flips
    distance = min(abs(value - f.at) for f in flips)
    return (-distance if level_of(value) in (WORSE_THAN_LEVEL_3, None) else distance), flips


def _boundary_case(value: float, flips: list[Flip]) -> str | None:
    for f in flips:
        if not f.drawn:
            continue
        if f.reading_uncertainty is None:
            continue
        if abs(value - f.at) <= f.reading_uncertainty:
            return (f"{f.input} = {value:.4g} {f.unit} lies within the reading uncertainty "
                    f"+- {f.reading_uncertainty:g} of the drawn boundary {f.boundary} at "
                    f"{f.at:.4g}: a boundary case")
    return None


def _json(x):
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


# --- the shipped pitch criteria ------------------------------------------------------------------
def damping_level(zeta: float, category: str, level3_min: float | None = None) -> int:
    """Table IV Level of ``zeta`` (limits inclusive)."""
    for level, (low, high) in bd.DAMPING[category].items():
        lo = level3_min if level == 3 and level3_min is not None else low.value
        if lo <= zeta <= high.value:
            return level
    return WORSE_THAN_LEVEL_3


def cap_table(category: str, aircraft_class: str | None) -> str:
    """The Figure 1-3 table of a category and class (Classes II-L, III in Category C apart)."""
    return "C-large" if category == "C" and aircraft_class in ("II-L", "III") else category


def cap_level(omega_rad_s: float, n_alpha_g_per_rad: float, table: str,
              floors: Mapping[tuple[int, str], float] | None = None) -> int:
    """Figure 1-3 Level of (omega_sp, n/alpha); ``floors`` overrides drawn floors (readings)."""
    cap = omega_rad_s**2 / n_alpha_g_per_rad
    for level, row in bd.CAP[table].items():
        omin = (floors or {}).get((level, "omega_min_rad_s"), row["omega_min_rad_s"].value)
        nmin = (floors or {}).get((level, "n_alpha_min_g_per_rad"),
                                  row["n_alpha_min_g_per_rad"].value)
        if (row["cap_min"].value <= cap <= row["cap_max"].value and omega_rad_s >= omin
                and n_alpha_g_per_rad >= nmin):
            return level
    return WORSE_THAN_LEVEL_3


def time_delay_level(tau_s: float) -> int:
    """3.5.3 Level of an equivalent delay (limits inclusive)."""
    for level, limit in bd.TIME_DELAY_MAX.items():
        if tau_s <= limit.value:
            return level
    return WORSE_THAN_LEVEL_3


def _other_conditions(condition: Mapping, level_at: Callable[[str, str | None], int | None]
                      ) -> list[Flip]:
    """Levels under the other categories (same class) and, in Category C, the other classes."""
    from bench.checks import CATEGORIES, CLASSES

    cat, cls = condition.get("category"), condition.get("class")
    here = level_at(cat, cls)
    out = []
    for other in CATEGORIES:
        if other != cat:
            lv = level_at(other, cls if other == "C" else cls)
            if lv is not None and lv != here:
                out.append(Flip("category", other, "", None, lv, f"Category {other}"))
    for other in CLASSES:
        if other != cls and cat == "C":
            lv = level_at(cat, other)
            if lv is not None and lv != here:
                out.append(Flip("class", other, "", None, lv, f"Class {other}"))
    return out


class DampingCriterion:
    """MIL-F-8785C 3.2.2.1.2 Table IV on the equivalent zeta_sp (MIL-STD-1797A 4.2.1.2)."""

    name, axis, source = "damping", "pitch", bd.DAMPING_SOURCE

    def judge(self, inputs, condition):
        zeta, cat = inputs.get("zeta"), condition.get("category")
        if not _finite(zeta) or cat not in bd.DAMPING:
            return None
        l3 = condition.get("level3_damping_min")
        level = damping_level(zeta, cat, l3)
        cands = [(v.value, f"zeta {'min' if k == 0 else 'max'} Level {lv}", 0.0, False)
                 for lv, pair in bd.DAMPING[cat].items() for k, v in enumerate(pair)]
        margin, flips = scan("zeta", zeta, "", lambda z: damping_level(z, cat, l3), cands)
        flips += _other_conditions(condition, lambda c, _cls: damping_level(zeta, c, l3))
        return CriterionResult(self.name, level, source_text(self.source), margin, "zeta", "",
                               {"zeta": margin}, tuple(flips), None, True, {"zeta": zeta},
                               note=_differs_note(bd.DAMPING[cat]))


class CapCriterion:
    """MIL-F-8785C 3.2.2.1.1 Figures 1-3 (omega_sp against n/alpha; MIL-STD-1797A 4.2.1.2)."""

    name, axis = "cap", "pitch"
    source = bd.CAP_SOURCE["C"]  # the category's own figure is named in each result

    def judge(self, inputs, condition):
        omega, na, cat = (inputs.get("omega_rad_s"), inputs.get("n_alpha_g_per_rad"),
                          condition.get("category"))
        if not (_finite(omega) and _finite(na) and na > 0) or cat not in bd.DAMPING:
            return None
        if cat == "C" and condition.get("class") is None:
            return None
        table = cap_table(cat, condition.get("class"))
        rows = bd.CAP[table]
        level = cap_level(omega, na, table)
        w_cands, n_cands = [], []
        for lv, row in rows.items():
            for key in ("cap_min", "cap_max"):
                c = row[key].value
                if math.isfinite(c) and c > 0:
                    w_cands.append((math.sqrt(c * na), f"CAP {c:g} line (Level {lv})", 0.0,
                                    False))
                    n_cands.append((omega**2 / c, f"CAP {c:g} line (Level {lv})", 0.0, False))
            fl = row["omega_min_rad_s"]
            if fl.value > 0:
                w_cands.append((fl.value, f"omega_sp floor {fl.value:g} rad/s (Level {lv})",
                                fl.reading_uncertainty, fl.drawn))
            fl = row["n_alpha_min_g_per_rad"]
            if fl.value > 0:
                n_cands.append((fl.value, f"n/alpha floor {fl.value:g} g/rad (Level {lv})",
                                fl.reading_uncertainty, fl.drawn))
        w_margin, w_flips = scan("omega_rad_s", omega, "rad/s",
                                 lambda w: cap_level(w, na, table), w_cands)
        n_margin, n_flips = scan("n_alpha_g_per_rad", na, "g/rad",
                                 lambda n: cap_level(omega, n, table), n_cands)
        flips = w_flips + n_flips
        t_flips = _inv_t_flips(n_flips, condition)
        flips += t_flips
        flips += _other_conditions(
            condition, lambda c, cls: None if c == "C" and cls is None
            else cap_level(omega, na, cap_table(c, cls)))
        case = _boundary_case(omega, w_flips) or _boundary_case(na, n_flips)
        margins = {"omega_rad_s": w_margin, "n_alpha_g_per_rad": n_margin}
        values = {"omega_rad_s": omega, "n_alpha_g_per_rad": na, "cap": omega**2 / na}
        speed = condition.get("airspeed_m_s")
        if t_flips:  # the 1/T_theta2 that gives this n/alpha at this airspeed, g n_alpha / V
            values["inv_t_theta2_rad_s"] = na * _G / speed
        return CriterionResult(
            self.name, level, source_text(bd.CAP_SOURCE[table]), w_margin, "omega_rad_s",
            "rad/s", margins, tuple(flips), case, True, values, note=_cap_note(rows))


def _inv_t_flips(n_flips: list[Flip], condition: Mapping) -> list[Flip]:
    """n/alpha flips as 1/T_theta2 = g (n/alpha) / V where n/alpha is V / (g T_theta2)."""
    speed = condition.get("airspeed_m_s")
    if not (_finite(speed) and speed > 0):
        return []
    g = _G
    return [Flip("inv_t_theta2_rad_s", f.at * g / speed, "rad/s", f.below, f.above,
                 f"{f.boundary} as 1/T_theta2 = g n_alpha / V at V = {speed:g} m/s",
                 None if f.reading_uncertainty is None else f.reading_uncertainty * g / speed,
                 f.drawn) for f in n_flips]


class TimeDelayCriterion:
    """MIL-F-8785C 3.5.3 allowable delay on the equivalent tau_e (MIL-STD-1797A 4.2.1.2)."""

    name, axis, source = "time_delay", "pitch", bd.DELAY_SOURCE

    def judge(self, inputs, condition):
        tau = inputs.get("tau_s")
        if not _finite(tau):
            return None
        cands = [(v.value, f"tau_e max Level {lv}", 0.0, False)
                 for lv, v in bd.TIME_DELAY_MAX.items()]
        margin, flips = scan("tau_s", tau, "s", time_delay_level, cands)
        return CriterionResult(self.name, time_delay_level(tau), source_text(self.source),
                               margin, "tau_s", "s", {"tau_s": margin}, tuple(flips), None,
                               True, {"tau_s": tau})


def omega_t_theta2_level(product: float, zeta: float, category: str) -> int:
    """Level of omega_sp T_theta2 (minima of :data:`bench.score.boundaries.OMEGA_T_THETA2_MIN`)."""
    for level, v in bd.OMEGA_T_THETA2_MIN[category].items():
        low = v.value
        if category == "C" and level == 2:
            (z0, p0), (z1, p1) = bd.OMEGA_T_THETA2_C2_EDGE
            if zeta < z0:
                low = p0 + (p1 - p0) * (z0 - max(zeta, z1)) / (z0 - z1)
        if product >= low:
            return level
    return WORSE_THAN_LEVEL_3


class OmegaTTheta2Criterion:
    """omega_sp T_theta2 (MIL-STD-1797A Appendix A 4.2.1.2), beside the overall Level."""

    name, axis, source = "omega_t_theta2", "pitch", bd.OMEGA_T_THETA2_SOURCE

    def judge(self, inputs, condition):
        omega, inv_t, zeta = (inputs.get("omega_rad_s"), inputs.get("inv_t_theta2_rad_s"),
                              inputs.get("zeta"))
        cat = condition.get("category")
        if not (_finite(omega) and _finite(inv_t) and inv_t > 0 and _finite(zeta)) \
                or cat not in bd.OMEGA_T_THETA2_MIN:
            return None
        product = omega / inv_t
        cands = [(v.value, f"omega_sp T_theta2 min Level {lv}", 0.0, False)
                 for lv, v in bd.OMEGA_T_THETA2_MIN[cat].items()]
        if cat == "C":
            cands.append((_c2_edge(zeta), "omega_sp T_theta2 Level 2 edge", 0.0, False))
        margin, flips = scan("omega_t_theta2", product, "",
                             lambda p: omega_t_theta2_level(p, zeta, cat), cands)
        return CriterionResult(self.name, omega_t_theta2_level(product, zeta, cat),
                               source_text(self.source), margin, "omega_t_theta2", "",
                               {"omega_t_theta2": margin}, tuple(flips), None, False,
                               {"omega_t_theta2": product}, note=self.source.note)


def _c2_edge(zeta: float) -> float:
    (z0, p0), (z1, p1) = bd.OMEGA_T_THETA2_C2_EDGE
    return p0 if zeta >= z0 else p0 + (p1 - p0) * (z0 - max(zeta, z1)) / (z0 - z1)


def _differs_note(rows) -> str | None:
    notes = [v.mil_std_1797a for pair in rows.values() for v in pair if v.mil_std_1797a]
    return "; ".join(dict.fromkeys(notes)) or None


def _cap_note(rows) -> str | None:
    notes = [v.mil_std_1797a for row in rows.values() for v in row.values() if v.mil_std_1797a]
    drawn = [f"{k} {v.value:g}" + (f" +- {v.reading_uncertainty:g}"
                                   if v.reading_uncertainty is not None else " (one reading)")
             for row in rows.values() for k, v in row.items() if v.drawn]
    parts = ([f"drawn floors (readings of the figure): {', '.join(dict.fromkeys(drawn))}"]
             if drawn else []) + list(dict.fromkeys(notes))
    return "; ".join(parts) or None


DAMPING = DampingCriterion()
CAP = CapCriterion()
TIME_DELAY = TimeDelayCriterion()
OMEGA_T_THETA2 = OmegaTTheta2Criterion()
