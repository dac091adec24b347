"""Flying-qualities evaluation of a study, from its store alone.

Per case: the MIL-STD-1797A 4.2.1.2 short-term pitch Level (:func:`bench.score.verdict.verdict`)
of the truth LOES and of every converged Monte Carlo run, summarised as the fraction of runs at each
Level 1-4, overall and per criterion (damping, CAP, time delay); and the fit quality of the
identified LOES: its MIL-STD-1797A mismatch J against the plant's stored frequency response and
whether the mismatch (plant / LOES) stays inside the envelopes of maximum unnoticeable added
dynamics (MIL-STD-1797A Appendix A, 4.2.1.2 discussion;
:func:`bench.score.verdict.mismatch_envelopes`).

n/alpha (:mod:`bench.score.n_alpha`). The flight condition (``case["info"]["flight_condition"]``:
``category``, ``class``, ``airspeed_m_s``, ``n_alpha_g_per_rad`` or None, ``n_alpha_source``)
decides it: an ``n_alpha_g_per_rad`` (given, or the plant's steady state that the harness stored)
is used for every LOES of the case; otherwise each LOES gets its own n/alpha = V / (g T_theta2)
from its own 1/T_theta2, so a scattered 1/T_theta2 scatters CAP.
A case without a usable flight condition (no category; Category C without a class; neither
n/alpha nor airspeed) is not judged, and says why (``skipped``).

Every run is counted: a run whose estimate counts (``converged``: accepted by the bench's rule,
``bench.score.acceptance``) gets a Level (a fit the verdict cannot judge is Level 4 with a fixed
``reason``), a run without a fit (refused by that rule, failed, or no finite estimate) is the
separate ``no_fit`` share, so the shares of a case add up to 1 over all its runs.

Beside the LOES verdict, the LOES-free pitch criteria (:mod:`bench.score.bandwidth`):
the MIL-STD-1797A 4.2.1.2 attitude bandwidth and phase delay of the plant's stored frequency
response (the truth's grid) and of the truth and median LOES, and Gibson's dropback of the truth
and median LOES (``pitch_criteria``).

The identified LOES of a case is the element-wise median of the five parameters
``b1, b0, a1, a0, tau_s`` over its converged runs (the curve ``bench.report.tables`` draws as
"median").
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from bench import forms, loes
from bench.score import bandwidth
from bench.score import criteria as crit
from bench.score import lateral as lateral_mod
from bench.score import n_alpha as n_alpha_mod
from bench.score.verdict import (
    ENVELOPE_BAND_RAD_S,
    VerdictInputError,
    mismatch_cost,
    verdict,
    within_envelopes,
)

__all__ = ["CRITERIA", "LEVELS", "NO_FIT", "SHARES", "evaluate_study", "evaluate_case", "judge",
           "aircraft_class", "median_theta", "plant_response", "bandwidth_response", "mismatch",
           "pitch_criteria", "user_criteria", "verdict_lines"]

CRITERIA = ("damping", "cap", "time_delay")
LEVELS = ("1", "2", "3", "4")
# runs without a fit (not converged, or no finite estimate): a separate share, so that the
# shares of LEVELS and NO_FIT add up to every run of the case
NO_FIT = "no_fit"
SHARES = (*LEVELS, NO_FIT)


def plant_response(store, case_index: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Return ``(omega_rad_s, h)``, the plant's stored frequency response, or None if absent."""
    arr = store.arrays(f"plant/{case_index}")
    if arr is None:
        return None
    return arr["omega_rad_s"], arr["re"] + 1j * arr["im"]


def bandwidth_response(store, case_index: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The plant's response on its bandwidth grid (``plant_bandwidth/N``, reaching past
    2 omega_180), else on the truth's grid (:func:`plant_response`); None if neither is stored."""
    arr = store.arrays(f"plant_bandwidth/{case_index}")
    if arr is None:
        return plant_response(store, case_index)
    return arr["omega_rad_s"], arr["re"] + 1j * arr["im"]


def user_criteria(store) -> tuple:
    """The criterion of the study's ``[verdict] boundaries`` file, as stored with the study."""
    from bench.score import user_boundaries

    given = (store.meta().get("verdict") or {}).get("boundaries")
    if not given:
        return ()
    return (user_boundaries.from_dict(given["content"], given["path"]),)


def median_theta(runs: list[dict]) -> np.ndarray | None:
    """Element-wise median of ``b1, b0, a1, a0, tau_s`` over the converged runs (None if none)."""
    rows = [[r["estimate"][k] for k in loes.PARAMS] for r in runs
            if r["converged"] and all(_finite(r["estimate"].get(k)) for k in loes.PARAMS)]
    if not rows:
        return None
    return np.median(np.asarray(rows, dtype=float), axis=0)


def judge(params: dict, flight_condition: dict, detail: bool = False, extra_criteria=(),
          extra_inputs=None) -> dict:
    """MIL-STD-1797A short-term pitch verdict of one LOES under a flight condition.

    Every LOES gets a Level: an unstable or non-minimum-phase LOES is Level 4 with a fixed
    ``reason`` (a key of :data:`bench.score.verdict.REASONS`) and its value in ``reason_value``.

    Parameters
    ----------
    params : dict
        The LOES, with ``zeta``, ``omega_rad_s``, ``tau_s``, ``inv_t_theta2_rad_s`` (and ``a0``
        when ``omega_rad_s`` is missing).
    flight_condition : dict
        ``category``, ``class`` (needed for Category C), ``altitude_m``, and
        ``n_alpha_g_per_rad`` or, when that is None, ``airspeed_m_s`` (each LOES then gets its
        own V / (g T_theta2), :func:`bench.score.n_alpha.n_alpha`).
    detail : bool, optional
        Add each criterion's source, margin and flips (``Verdict.detail_dict``); off for the
        Monte Carlo runs.
    extra_criteria, extra_inputs : optional
        A user's criteria and further inputs (bandwidth) for them
        (:func:`bench.score.verdict.verdict`).

    Returns
    -------
    dict
        ``level``, ``criteria`` (Level per criterion), ``reason``, ``reason_value``, the inputs
        ``zeta``, ``omega_rad_s``, ``tau_s``, ``n_alpha_g_per_rad`` used and ``cap``; or
        ``{"level": None, "reason": str}`` when the inputs cannot be judged at all (no finite
        estimate, no category or class).

    Examples
    --------
    >>> fc = {"category": "C", "class": "IV", "airspeed_m_s": 61.25, "n_alpha_g_per_rad": None}
    >>> judge({"zeta": 0.61, "omega_rad_s": 1.02, "tau_s": 0.047,
    ...        "inv_t_theta2_rad_s": 0.51}, fc)["level"]
    1
    >>> judge({"zeta": -0.1, "omega_rad_s": 1.02, "tau_s": 0.047,
    ...        "inv_t_theta2_rad_s": 0.51}, fc)["reason"]
    'unstable'
    """
    inv_t = params.get("inv_t_theta2_rad_s")
    omega, zeta = params.get("omega_rad_s"), params.get("zeta")
    if not _finite(omega) and _finite(params.get("a0")) and params["a0"] <= 0:
        omega = math.nan  # a0 <= 0: unstable, no omega_sp
        zeta = zeta if _finite(zeta) else math.nan
    try:
        n_alpha = flight_condition.get("n_alpha_g_per_rad")
        if n_alpha is None and not (_finite(inv_t) and inv_t <= 0):
            n_alpha = n_alpha_mod.n_alpha(flight_condition, inv_t_theta2_rad_s=inv_t).value
        v = verdict(zeta, omega, params.get("tau_s"), n_alpha,
                    flight_condition.get("category"), inv_t,
                    aircraft_class=aircraft_class(flight_condition),
                    altitude_m=flight_condition.get("altitude_m"), a0=params.get("a0"),
                    detail=detail, airspeed_m_s=flight_condition.get("airspeed_m_s"),
                    flight_phase=flight_condition.get("flight_phase"),
                    extra_inputs=extra_inputs, extra_criteria=tuple(extra_criteria))
    except VerdictInputError as exc:
        return {"level": None, "reason": str(exc)}
    out = {"level": v.level, "criteria": dict(v.criteria),
           "zeta": v.zeta if _finite(v.zeta) else None,
           "omega_rad_s": v.omega_rad_s if _finite(v.omega_rad_s) else None,
           "tau_s": v.tau_s, "cap": v.cap, "n_alpha_g_per_rad": v.n_alpha_g_per_rad,
           "reason": v.reason, "reason_value": dict(v.reason_value)}
    if detail:
        out.update(_json_safe(v.detail_dict()))
    return out


def aircraft_class(flight_condition: dict) -> str | None:
    """The MIL-F-8785C class of a flight condition: key ``class`` (``aircraft_class`` as the
    plants' :class:`bench.plants.base.FlightCondition` stores it)."""
    return flight_condition.get("class", flight_condition.get("aircraft_class"))


def mismatch(theta, omega_rad_s, h) -> dict:
    """Fit quality of the LOES ``theta`` against the plant response ``h`` at ``omega_rad_s``.

    Returns
    -------
    dict
        ``cost_J`` (MIL-STD-1797A mismatch J), ``within_envelopes`` (plant / LOES inside the
        envelopes at every frequency they are defined at), ``fraction_within`` (of those
        frequencies), ``outside_rad_s`` (the frequencies outside, rounded to 4 digits) and
        ``not_checked_rad_s`` (outside :data:`bench.score.verdict.ENVELOPE_BAND_RAD_S`).
    """
    omega = np.asarray(omega_rad_s, dtype=float)
    g = loes.response(theta, omega)
    dgain_db, dphase_deg = loes.mismatch_db_deg(h, g)
    low, high = ENVELOPE_BAND_RAD_S
    defined = (omega >= low) & (omega <= high)
    inside = within_envelopes(omega[defined], dgain_db[defined], dphase_deg[defined]) \
        if defined.any() else np.zeros(0, dtype=bool)
    return {"cost_J": mismatch_cost(omega, h, g),
            "within_envelopes": bool(inside.all()) if inside.size else None,
            "fraction_within": float(inside.mean()) if inside.size else None,
            "outside_rad_s": [round(float(w), 4) for w in omega[defined][~inside]],
            "not_checked_rad_s": [round(float(w), 4) for w in omega[~defined]]}


def evaluate_case(store, case: dict, extra_criteria=()) -> dict:
    """Flying-qualities evaluation of one stored case (see :func:`evaluate_study`)."""
    runs = store.runs(case["case_index"])
    converged = [r for r in runs if r["converged"]]
    out = {"case_index": case["case_index"], "label": case["label"],
           "params": dict(case["params"]), "runs": len(runs), "converged": len(converged)}
    fc = (case.get("info") or {}).get("flight_condition")
    reason = _unusable_flight_condition(fc)
    out["flight_condition"] = fc
    form = forms.of(case["truth"])
    if not set(loes.PARAMS) <= set(form.params):  # no pitch LOES: the lateral criteria judge it
        out["skipped"] = (f"form {form.name!r} has no pitch LOES (MIL-STD-1797A 4.2.1 judges "
                          "q/Fes); its MIL-F-8785C lateral Levels are under \"lateral\"")
        out["lateral"] = lateral_levels(case, runs, fc, form)
        out["fit"] = {"skipped": out["skipped"]}
        out["pitch_criteria"] = None
        return out
    out["skipped"] = reason
    out["pitch_criteria"] = pitch_criteria(store, case, converged,
                                           category=(fc or {}).get("category"))
    if reason is None:
        out.update(_verdicts(case, runs, fc, extra_criteria, out["pitch_criteria"]))
    out["fit"] = _fit(store, case, converged)
    if reason is None:
        out["plant_levels"] = _plant_levels(out["pitch_criteria"], fc, extra_criteria)
        out["verdict_lines"] = verdict_lines(out)
    return out


def verdict_lines(ev: dict) -> list[str]:
    """What the verdict of a case must say first: where the LOES verdict does not apply (the
    mismatch leaves the envelopes), where another criterion disagrees with its Level, boundary
    cases, and the truth's margins (:func:`bench.score.criteria.margin_lines`)."""
    truth = ev.get("truth") or {}
    level = truth.get("level")
    lines = []
    fit = ev.get("fit") or {}
    for which in ("truth", "median"):
        m = fit.get(which) or {}
        if m.get("within_envelopes") is False:
            where = _frequency_ranges(m.get("outside_rad_s") or [])
            lines.append(f"LOES verdict not applicable ({which} LOES): the mismatch plant / LOES "
                         f"leaves the MIL-STD-1797A Appendix A envelopes of maximum unnoticeable "
                         f"added dynamics at {where} rad/s")
    for name, r in (ev.get("plant_levels") or {}).items():
        if r.get("level") is not None and level is not None and r["level"] != level:
            lines.append(f"the plant's {name} says Level {r['level']} where the truth LOES says "
                         f"Level {level} ({r['source']})")
    lines += [f"truth LOES: {c}" for c in truth.get("conflicts") or []]
    drop = ((ev.get("pitch_criteria") or {}).get("truth") or {}).get("loes_dropback") or {}
    if drop.get("in_region") is False and level == 1:
        lines.append(f"Gibson's dropback of the truth LOES is outside his satisfactory region "
                     f"({drop.get('region_reason')}) where the LOES verdict says Level 1")
    lines += [f"boundary case (truth LOES): {c}" for c in truth.get("boundary_cases") or []]
    lines += [f"truth LOES {line}"
              for line in crit.margin_lines(truth.get("levels") or {}, names=("cap",))]
    return lines


def _frequency_ranges(omegas: list[float]) -> str:
    if not omegas:
        return "no frequency"
    if len(omegas) <= 4:
        return ", ".join(f"{w:.3g}" for w in omegas)
    return f"{len(omegas)} frequencies from {min(omegas):.3g} to {max(omegas):.3g}"


def _plant_levels(pitch: dict, fc: dict, extra_criteria) -> dict:
    """Levels of the user's criteria on the plant's own bandwidth / phase delay."""
    plant = pitch.get("plant") or {}
    inputs = {k: plant[k] for k in ("omega_bw_rad_s", "tau_p_s") if plant.get(k) is not None}
    if not inputs or not extra_criteria:
        return {}
    condition = {"category": fc.get("category"), "class": aircraft_class(fc)}
    out = {}
    for c in extra_criteria:
        r = c.judge(inputs, condition)
        if r is not None:
            out[c.name] = _json_safe(r.to_dict())
    return out


def _json_safe(doc):
    if isinstance(doc, dict):
        return {k: _json_safe(v) for k, v in doc.items()}
    if isinstance(doc, list | tuple):
        return [_json_safe(v) for v in doc]
    return None if isinstance(doc, float) and not math.isfinite(doc) else doc


def lateral_levels(case: dict, runs: list[dict], fc: dict | None, form) -> dict:
    """MIL-F-8785C lateral-directional Levels (:func:`bench.score.lateral.lateral_verdict`) of
    the truth and of every converged run of a case whose form gives lateral inputs (roll mode
    ``t_r_s``, ``tau_p_s``; Dutch roll ``zeta_d``, ``omega_d_rad_s``): ``truth`` (Level and
    criteria), ``level_fractions`` over all runs (``no_fit`` for runs without a Level), and
    ``criteria_fractions``; or ``{"skipped": reason}``."""
    inputs = [k for k in lateral_mod.INPUTS if k in form.scored_names]
    if not inputs:
        return {"skipped": f"form {form.name!r} gives no MIL-F-8785C lateral input"}
    fc = fc or {}
    category, cls = fc.get("category"), aircraft_class(fc)

    def judge_lateral(values):
        given = {k: values.get(k) for k in inputs}
        if not all(_finite(v) for v in given.values()):
            return None
        try:
            return lateral_mod.lateral_verdict(category, cls, **given)
        except VerdictInputError:
            return None

    try:
        truth = lateral_mod.lateral_verdict(category, cls, **{k: case["truth"][k]
                                                              for k in inputs})
    except VerdictInputError as exc:
        return {"skipped": str(exc)}
    judged = [v for v in (judge_lateral(r["estimate"]) for r in runs if r["converged"]) if v]
    names = list(truth.criteria)
    return {"source": "MIL-F-8785C 3.3.1.1 Table VI, 3.3.1.2 Table VII, 3.5.3",
            "category": truth.category, "class": truth.aircraft_class,
            "truth": {"level": truth.level, "criteria": dict(truth.criteria)},
            "judged": len(judged), "no_fit": len(runs) - len(judged),
            "level_fractions": _shares([v.level for v in judged], len(runs)),
            "criteria_fractions": {c: _shares([v.criteria[c] for v in judged], len(runs))
                                   for c in names}}


def pitch_criteria(store, case: dict, converged: list[dict], category: str | None = None) -> dict:
    """Bandwidth / phase delay and dropback beside the LOES verdict (module docstring).

    Returns
    -------
    dict
        ``plant``: :func:`bench.score.bandwidth.pitch_bandwidth` of the stored plant response
        (or ``{"reason": ...}``); ``truth`` and ``median``:
        :func:`bench.score.bandwidth.pitch_criteria` of those LOES (``median`` None without a
        converged run).
    """
    response = bandwidth_response(store, case["case_index"])
    plant = (bandwidth.pitch_bandwidth(*response) if response is not None else
             {"reason": f"no plant response stored (arrays plant/{case['case_index']})"})
    truth = np.array([case["truth"].get(k, math.nan) for k in loes.PARAMS], dtype=float)
    theta = median_theta(converged)
    band = case["truth"].get("band_rad_s")
    return {"plant": plant,
            "truth": bandwidth.pitch_criteria(truth, band_rad_s=band, category=category),
            "median": (bandwidth.pitch_criteria(theta, band_rad_s=band, category=category)
                       if theta is not None else None)}


def evaluate_study(store) -> list[dict]:
    """Flying-qualities evaluation of every case of a study, from its store alone.

    Parameters
    ----------
    store : bench.study.store.Store
        An open study store (``Store.open_existing(out_dir)``).

    Returns
    -------
    list of dict
        One JSON-able dict per case, in case order:

        - ``case_index``, ``label``, ``params``, ``runs``, ``converged``;
        - ``flight_condition`` (as stored, or None) and ``skipped``: None, or why no verdict was
          made (no flight condition, no category, neither n/alpha nor airspeed);
        - ``category``, ``class``, ``n_alpha_g_per_rad`` and ``n_alpha_source``
          (``"flight_condition"``, ``"plant steady state"`` or ``"airspeed"``: each LOES its own
          V / (g T_theta2));
        - ``truth`` and ``truth_complex_ls``: verdicts (``level``, ``criteria``, ``cap``,
          ``n_alpha_g_per_rad``, ``reason``) of the MIL-STD truth LOES and of the complex-LS LOES;
        - ``judged``: converged runs with a Level; ``no_fit``: runs without one;
          ``not_judged``: ``{reason: count}`` of converged runs whose estimate could not be
          judged at all (not finite); ``worse_than_3_reasons``: ``{reason: count}`` of the runs
          graded Level 4 as unstable or non-minimum-phase;
        - ``level_fractions``: ``{"1": f1, ..., "4": f4, "no_fit": f}`` over all runs (summing
          to 1; None if the case has no runs); ``criteria_fractions``: the same per criterion;
          ``level_1_fraction_of_converged``;
        - ``median``: the identified LOES (element-wise median of the converged runs) with its
          verdict;
        - ``fit``: ``reference`` (what the envelopes are drawn around), and for ``truth`` and
          ``median`` the :func:`mismatch` dict; ``runs_within_envelopes_fraction`` over the
          converged runs; ``truth_cost_J`` as stored; or ``fit = {"skipped": reason}`` when the
          plant's response is not stored;
        - ``pitch_criteria``: :func:`pitch_criteria` (bandwidth, phase delay, dropback).

    Examples
    --------
    >>> from bench.study.store import Store
    >>> with Store.open_existing("reports/table2") as store:  # doctest: +SKIP
    ...     cases = evaluate_study(store)
    >>> cases[0]["truth"]["level"], cases[0]["level_fractions"]  # doctest: +SKIP
    (1, {'1': 1.0, '2': 0.0, '3': 0.0, '4': 0.0, 'no_fit': 0.0})
    """
    extra = user_criteria(store)
    return [evaluate_case(store, case, extra) for case in store.cases()]


# --- helpers ---------------------------------------------------------------------------------
def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _unusable_flight_condition(fc) -> str | None:
    if not isinstance(fc, dict):
        return ("no flight condition stored with the case (the plant model has no "
                "[flight_condition] table, or the store predates it)")
    if fc.get("category") not in ("A", "B", "C"):
        if fc.get("category") is None:
            return ("flight condition has no category: flight_condition.category must be "
                    "given (A, B or C; no default)")
        return f"flight condition has no category A, B or C (got {fc.get('category')!r})"
    if fc["category"] == "C" and aircraft_class(fc) is None:
        return ("flight condition has no class: flight_condition.class must be given for "
                "Category C (MIL-F-8785C Figure 3)")
    if fc.get("n_alpha_g_per_rad") is None and fc.get("airspeed_m_s") is None:
        return "flight condition gives neither n_alpha_g_per_rad nor airspeed_m_s"
    return None


def _shares(levels: list[int], runs: int) -> dict[str, float] | None:
    """Shares of every run: Level 1-4 of the graded runs and ``no_fit`` for the rest."""
    if runs == 0:
        return None
    out = {k: levels.count(int(k)) / runs for k in LEVELS}
    out[NO_FIT] = (runs - len(levels)) / runs
    return out


def _verdicts(case: dict, runs: list[dict], fc: dict, extra=(), pitch=None) -> dict:
    converged = [r for r in runs if r["converged"]]
    pitch = pitch or {}

    def detailed(params, which):
        bw = ((pitch.get(which) or {}).get("loes_bandwidth")) or {}
        inputs = {k: bw[k] for k in ("omega_bw_rad_s", "tau_p_s") if bw.get(k) is not None}
        return judge(params, fc, detail=True, extra_criteria=extra, extra_inputs=inputs)

    judged = [judge(r["estimate"], fc) for r in converged]
    ok = [j for j in judged if j["level"] is not None]
    theta = median_theta(converged)
    median = None
    if theta is not None:
        params = dict(zip(loes.PARAMS, (float(x) for x in theta), strict=True))
        params.update(loes.derived(theta))
        params = {k: v if _finite(v) else None for k, v in params.items()}  # JSON: no NaN
        median = {"params": params, "verdict": detailed(params, "median")}
    cls = (case.get("info") or {}).get("truth_complex_ls")
    overall = [j["level"] for j in ok]
    source = n_alpha_mod.n_alpha(fc) if fc.get("n_alpha_g_per_rad") is not None else None
    return {
        "category": fc["category"],
        "class": aircraft_class(fc),
        "n_alpha_source": (fc.get("n_alpha_source") or source.source) if source else "airspeed",
        "n_alpha_g_per_rad": fc.get("n_alpha_g_per_rad"),
        "phase": crit.phase_text(fc),
        "truth": detailed(case["truth"], "truth"),
        "truth_complex_ls": judge(cls, fc, detail=True) if cls else None,
        "judged": len(ok),
        "not_judged": dict(Counter(j["reason"] for j in judged if j["level"] is None)),
        "no_fit": len(runs) - len(ok),
        "worse_than_3_reasons": dict(Counter(j["reason"] for j in ok if j["reason"])),
        "level_fractions": _shares(overall, len(runs)),
        "criteria_fractions": {c: _shares([j["criteria"][c] for j in ok], len(runs))
                               for c in CRITERIA},
        "level_1_fraction_of_converged": (overall.count(1) / len(converged)) if converged
        else None,
        "median": median,
    }


def _fit(store, case: dict, converged: list[dict]) -> dict:
    response = plant_response(store, case["case_index"])
    if response is None:
        return {"skipped": f"no plant response stored (arrays plant/{case['case_index']})"}
    omega, h = response
    truth_theta = np.array([case["truth"][k] for k in loes.PARAMS], dtype=float)
    theta = median_theta(converged)
    inside = []
    for r in converged:
        run_theta = np.array([r["estimate"].get(k, math.nan) for k in loes.PARAMS], dtype=float)
        fit = _safe_mismatch(run_theta, omega, h)
        inside.append(fit is not None and fit["within_envelopes"])
    truth_cost = case["truth"].get("cost")
    return {
        "reference": "each LOES: the plant / LOES ratio is checked against the envelopes",
        "band_rad_s": [float(omega[0]), float(omega[-1])], "points": int(omega.size),
        "truth_cost_J": truth_cost if _finite(truth_cost) else None,
        "truth": _safe_mismatch(truth_theta, omega, h),
        "median": _safe_mismatch(theta, omega, h) if theta is not None else None,
        "runs_within_envelopes_fraction": float(np.mean(inside)) if inside else None,
    }


def _safe_mismatch(theta, omega, h) -> dict | None:
    """:func:`mismatch`, or None for a LOES whose response is not finite and nonzero."""
    if not np.all(np.isfinite(theta)):
        return None
    with np.errstate(all="ignore"):
        try:
            return mismatch(theta, omega, h)
        except VerdictInputError:
            return None
