"""How reports name and show the scored quantities: each form's (:attr:`bench.forms.Form.scored`),
whose :class:`bench.forms.Quantity` carries its short name, units and digits.

Values are stored in the documented units (``tau_s`` in seconds); tables show tau in ms.
"""

from __future__ import annotations

from bench.forms import QUANTITIES, Quantity

__all__ = ["Quantity", "QUANTITIES", "INPUT_WORDS", "case_words", "case_name", "natural_key",
           "bandwidth_text",
           "dropback_text"]

# input kinds as flight test writes them (bench.inputs); others are shown as they are
INPUT_WORDS = {"3211": "3-2-1-1", "doublet": "doublet", "pulse": "pulse", "step": "step",
               "sweep": "sweep", "multisine": "multisine"}


def natural_key(key: str, value) -> tuple:
    """A sort key putting a parameter's values in their natural order: turbulence severities
    none, light, moderate, severe (``bench.turbulence.SEVERITIES``), numbers by value, the rest
    by their text."""
    from bench.turbulence import SEVERITIES

    if key == "turbulence.severity" and value in SEVERITIES:
        return (0, SEVERITIES.index(value), "")
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (1, float(value), "")
    return (2, 0.0, str(value))


def case_words(params: dict) -> str:
    """A case named in words from its matrix parameters, e.g. ``"3-2-1-1, 20 % noise,
    czt-eem-oem"``: group labels and input kinds as names first, any other key as ``key value``,
    then the noise level in per cent and the method by its name."""
    first, rest, last = [], [], []
    for key, value in params.items():
        if key == "noise.level":
            last.insert(0, f"{float(value) * 100:g} % noise")
        elif key == "identify.method":
            last.append(str(value))
        elif key == "input.kind" or "." not in key:  # a group's label, e.g. the excitation
            first.append(INPUT_WORDS.get(str(value), str(value)))
        else:
            rest.append(f"{key} {value}")
    return ", ".join(first + rest + last)


def case_name(case: dict) -> str:
    """A result document's case in words (:func:`case_words` of its ``params``), its stored
    label where it has no parameters."""
    return case_words(case.get("params") or {}) or case.get("label") or "base"


def bandwidth_text(result: dict | None) -> str:
    """A :func:`bench.score.bandwidth.pitch_bandwidth` result in words: omega_BW (which margin
    limits it), omega_180 and tau_p, each "n/a" with its reason where it could not be formed."""
    if not result:
        return "n/a"
    reasons = result.get("reasons") or ([result["reason"]] if result.get("reason") else [])
    if result.get("omega_bw_rad_s") is None:
        return f"n/a ({'; '.join(reasons) or 'no bandwidth'})"
    parts = [f"omega_BW {result['omega_bw_rad_s']:.3g} rad/s ({result['limited_by']} margin)"]
    w180 = result.get("omega_180_rad_s")
    parts.append(f"omega_180 {w180:.3g} rad/s" if w180 is not None else "omega_180 n/a")
    tau_p = result.get("tau_p_s")
    parts.append(f"tau_p {1e3 * tau_p:.1f} ms" if tau_p is not None else "tau_p n/a")
    if result.get("extrapolated"):
        reasons = [*reasons, f"the LOES's extrapolation: {result['extrapolated']}"]
    text = ", ".join(parts)
    return f"{text} ({'; '.join(reasons)})" if reasons else text


def dropback_text(result: dict | None) -> str:
    """A :func:`bench.score.bandwidth.dropback` result in words, with Gibson's region."""
    if not result or result.get("db_over_qss_s") is None:
        return f"n/a ({(result or {}).get('reason', 'no LOES')})"
    if result.get("in_region") is None:
        where = result.get("region_reason") or "region not applicable"
    else:
        where = ("inside Gibson's satisfactory region" if result["in_region"]
                 else f"outside Gibson's satisfactory region: {result['region_reason']}")
    return (f"DB/q_ss {result['db_over_qss_s']:.3f} s, q_peak/q_ss "
            f"{result['qpeak_over_qss']:.2f}, {where}")
