"""Composing a pitch verdict for the command line: n/alpha, the Level with its criteria, its
uncertainty and the text that states it.

``verdict`` and ``identify --category`` call these; the rules live in :mod:`bench.score.verdict`
(Levels), :mod:`bench.score.criteria` (sources, margins, plugins), :mod:`bench.score.n_alpha`
(n/alpha), :mod:`bench.score.level_uncertainty` (probabilities) and
:mod:`bench.score.bandwidth` (the LOES-free cross-checks).
"""

from __future__ import annotations

import math

import numpy as np

from bench import loes
from bench.score import bandwidth
from bench.score import boundaries as bd
from bench.score import verdict as verdict_mod
from bench.score.level_uncertainty import level_probabilities
from bench.score.n_alpha import n_alpha as n_alpha_of

__all__ = ["pitch_verdict", "level_uncertainty", "loes_pitch_criteria", "bandwidth_inputs",
           "cap_limits_text", "verdict_lines", "interval_warnings"]


def bandwidth_inputs(pitch_criteria: dict | None) -> dict:
    """``omega_bw_rad_s`` and ``tau_p_s`` of a bandwidth result (the LOES's), where formed."""
    bw = (pitch_criteria or {}).get("loes_bandwidth") or {}
    return {k: bw[k] for k in ("omega_bw_rad_s", "tau_p_s") if bw.get(k) is not None}


def loes_pitch_criteria(zeta, omega, tau, inv_t, category=None) -> dict:
    """Bandwidth and dropback of a verdict's LOES (its gain enters neither), or why not: both
    need 1/T_theta2."""
    if inv_t is None:
        why = {"reason": "needs 1/T_theta2: give --estimate FILE or --inv-t-theta2"}
        return {"loes_bandwidth": why, "loes_dropback": dict(why)}
    return bandwidth.pitch_criteria(loes.from_modal(zeta, omega, inv_t, tau), category=category)


def pitch_verdict(zeta, omega, tau, inv_t, n_alpha, airspeed, category, *, extra_inputs=None,
                  extra_criteria=(), **options) -> verdict_mod.Verdict:
    """The MIL-STD-1797A 4.2.1.2 verdict with every criterion's source and margin.

    n/alpha from ``n_alpha``, else V / (g T_theta2) from ``airspeed`` and ``inv_t``
    (:func:`bench.score.n_alpha.n_alpha`). ``options``: ``aircraft_class``, ``altitude_m``,
    ``level3_damping_min_above_20000ft``, ``flight_phase`` of
    :func:`bench.score.verdict.verdict`.

    Raises
    ------
    bench.score.verdict.VerdictInputError
        A value breaks its rule (the message starts with the parameter's name).
    """
    if n_alpha is None and airspeed is not None and inv_t is not None and inv_t > 0:
        n_alpha = n_alpha_of({"airspeed_m_s": airspeed}, inv_t_theta2_rad_s=inv_t).value
    if n_alpha is None and not (inv_t is not None and inv_t <= 0):
        raise verdict_mod.VerdictInputError("n_alpha_g_per_rad must be given (finite and > 0)")
    return verdict_mod.verdict(zeta, omega, tau, n_alpha, category, inv_t_theta2_rad_s=inv_t,
                               airspeed_m_s=airspeed, extra_inputs=extra_inputs,
                               extra_criteria=tuple(extra_criteria), **options)


def level_uncertainty(theta, cov, v: verdict_mod.Verdict, airspeed, per_draw: bool
                      ) -> dict | None:
    """Level probabilities of ``v`` around ``theta`` with ``cov``; None without a finite 5 x 5
    covariance. ``per_draw``: n/alpha is V / (g T_theta2) of each draw (else held)."""
    theta, cov = np.asarray(theta, dtype=float), np.asarray(cov, dtype=float)
    if theta.shape[0] < 5 or cov.shape[0] < 5 or not np.all(np.isfinite(cov[:5, :5])):
        return None
    fc = {"category": v.category, "class": v.aircraft_class, "airspeed_m_s": airspeed,
          "n_alpha_g_per_rad": None if per_draw else v.n_alpha_g_per_rad}
    result = level_probabilities(theta[:5], cov[:5, :5], fc)
    result["covariance_theta"] = cov[:5, :5].tolist()
    return result


def interval_warnings(estimate: dict, std_error: dict, v: dict) -> list[str]:
    """A quantity whose 95 % interval (+- 1.96 standard errors) reaches another Level, each
    end judged with the others at the estimate (n/alpha held as given).

    ``v`` is the verdict document (``Verdict.to_dict()``) of ``estimate``.
    """
    from bench.score.stats import STAT_KEYS

    inputs = v["inputs"]
    judged = [k for k in STAT_KEYS if k != "inv_t_theta2_rad_s"]
    out = []
    for key in judged:
        e = std_error.get(key)
        if e is None or not math.isfinite(e):
            continue
        levels = set()
        for end in (estimate[key] - 1.96 * e, estimate[key] + 1.96 * e):
            vals = {**{k: inputs[k] for k in judged}, key: end}
            try:
                levels.add(verdict_mod.verdict(
                    vals["zeta"], vals["omega_rad_s"], vals["tau_s"], inputs["n_alpha_g_per_rad"],
                    v["category"], inv_t_theta2_rad_s=inputs.get("inv_t_theta2_rad_s"),
                    aircraft_class=v.get("class"), detail=False).level)
            except verdict_mod.VerdictInputError:
                continue
        if levels - {v["level"]}:
            out.append(f"the 95 % interval of {key} ({estimate[key] - 1.96 * e:.4g} .. "
                       f"{estimate[key] + 1.96 * e:.4g}) reaches Level "
                       f"{', '.join(map(str, sorted(levels | {v['level']})))}: the level is "
                       "not certain")
    return out


def cap_limits_text(category: str, aircraft_class: str | None = None) -> str:
    """The CAP limits of each Level of a category (and class), with their figure."""
    table = "C-large" if category == "C" and aircraft_class in ("II-L", "III") else category
    parts = []
    for lv, row in bd.CAP[table].items():
        text = f"Level {lv} {row['cap_min'].value:g}..{row['cap_max'].value:g}"
        if row["omega_min_rad_s"].value:
            text += f" with omega >= {row['omega_min_rad_s'].value:g} rad/s"
        if row["n_alpha_min_g_per_rad"].value:
            text += f", n/alpha >= {row['n_alpha_min_g_per_rad'].value:g} g/rad"
        parts.append(text)
    return f"limits ({bd.CAP_SOURCE[table].text()}) " + "; ".join(parts)


def verdict_lines(doc: dict) -> list[str]:
    """The lines that open a verdict: conflicts and boundary cases first, then each
    criterion's Level with its source and margin (``Verdict.to_dict()``)."""
    lines = [f"warning: {c}" for c in doc.get("conflicts") or []]
    lines += [f"boundary case: {c}" for c in doc.get("boundary_cases") or []]
    for name, r in (doc.get("levels") or {}).items():
        level = "n/a" if r["level"] is None else f"Level {r['level']}"
        margin = r.get("margin")
        unit = f" {r['margin_unit']}" if r.get("margin_unit") else ""
        m = "" if margin is None else f", margin {margin:+.3g}{unit} in {r['margin_input']}"
        beside = "" if r.get("in_overall") else " (beside the overall Level)"
        lines.append(f"  {name:14s} {level}{beside}{m}  [{r['source']}]")
        flips = [f for f in r.get("flips") or [] if f["input"] not in ("category", "class")]
        near = _nearest_flips(flips, r.get("values") or {})
        for f in near:
            unc = f["reading_uncertainty"]
            u = ("" if not f["drawn"] else " (a drawn line, reading +- unknown)" if unc is None
                 else f" (a drawn line, reading +- {unc:.3g})")
            unit = f" {f['unit']}" if f["unit"] else ""
            lines.append(f"      Level {f['below']} below / {f['above']} above "
                         f"{f['input']} = {f['at']:.4g}{unit}: {f['boundary']}{u}")
        if r.get("reason"):
            lines.append(f"      {r['reason']}")
    return lines


def _nearest_flips(flips: list[dict], values: dict) -> list[dict]:
    """Per input, the flip nearest to the verdict's value."""
    out = {}
    for f in flips:
        value = values.get(f["input"])
        d = abs(f["at"] - value) if isinstance(value, float | int) else math.inf
        if f["input"] not in out or d < out[f["input"]][0]:
            out[f["input"]] = (d, f)
    return [f for _, f in out.values()]
