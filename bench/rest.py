"""How far a record is from rest at its end, and the leakage that implies (issue 23).

A frequency-domain identifier transforms the record over ``[0, T]`` as if the response stopped at
``T``. When the output has not come back to rest, the part of the response after ``T`` is missing
from its transform; with the output ``y(T)`` and its slope ``y'(T)`` at the end, a tail
continuing from them contributes about ``y(T) e^(-j w T) / (j w)`` and
``y'(T) e^(-j w T) / (j w)^2`` to the Fourier integral ``int_0^inf y e^(-j w t) dt`` (integrate
by parts at ``t = T``; exact for a tail that stays at ``y(T)`` resp. grows as ``y'(T) t``, an
upper estimate for one that decays). So the relative leakage at frequency ``w`` is at most

    (|y(T)| / w + |y'(T)| / w^2) / |Y(w)|,

largest at the band's low end, where ``Y(w)`` is the record's own transform. The end-term
(periodicity) corrections some identifiers carry absorb part of it, not all (the F-16's
30 s 3-2-1-1 ends with q at -1.6 % of its peak and still growing: cifer-mil's zeta -5.5 %
against the truth).

The measure: ``y(T)`` and ``y'(T)`` from a straight-line least-squares fit to the last
:data:`END_FIT_S` seconds (at least 5 samples), so sensor noise on a real record does not pass
for a slope; both are given as fractions of the output's peak ``max |y|`` (the slope times
1 s). ``y`` is the record as the identifier sees it (after ``identify --remove-offset``): the
leakage is that of the transform it takes.
A record is *at rest* when both are at most :data:`REST_LIMIT`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["REST_LIMIT", "END_FIT_S", "end_of_record", "rest_warning"]

REST_LIMIT = 0.005  # 0.5 % of the peak: the threshold for a one-line warning
END_FIT_S = 0.5  # the straight line giving y(T) and y'(T) is fitted over the last 0.5 s


def _end_line(time_s: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    dt = float(time_s[1] - time_s[0])
    m = min(len(y), max(5, int(round(END_FIT_S / dt)) + 1))
    t, v = time_s[-m:] - time_s[-1], y[-m:]
    slope, value = np.polyfit(t, v, 1)
    return float(value), float(slope)


def end_of_record(time_s, outputs, band_low_rad_s: float | None = None,
                  names=None) -> dict:
    """How far ``outputs`` (one column per output) are from rest at the record's end.

    Returns ``{"end_value_fraction", "end_slope_fraction_1s", "at_rest", "limit",
    "leakage_at_band_low"}`` for the worst output (and ``"output"`` its name or index);
    ``leakage_at_band_low`` is the module's estimate at ``band_low_rad_s`` (None without it).
    """
    time_s = np.asarray(time_s, dtype=float)
    ys = np.asarray(outputs, dtype=float)
    ys = ys[:, None] if ys.ndim == 1 else ys
    worst = None
    dt = float(time_s[1] - time_s[0])
    for j in range(ys.shape[1]):
        y = ys[:, j]
        peak = float(np.max(np.abs(y)))
        if peak == 0 or len(y) < 3:
            continue
        value, slope = _end_line(time_s, y)
        doc = {"output": names[j] if names else j,
               "end_value_fraction": abs(value) / peak,
               "end_slope_fraction_1s": abs(slope) * 1.0 / peak,
               "leakage_at_band_low": None}
        if band_low_rad_s is not None and band_low_rad_s > 0:
            w = float(band_low_rad_s)
            transform = abs(dt * np.sum(y * np.exp(-1j * w * time_s)))
            if transform > 0:
                doc["leakage_at_band_low"] = (abs(value) / w + abs(slope) / w ** 2) / transform
        score = max(doc["end_value_fraction"], doc["end_slope_fraction_1s"])
        if worst is None or score > worst[0]:
            worst = (score, doc)
    if worst is None:
        return {"end_value_fraction": None, "end_slope_fraction_1s": None, "at_rest": None,
                "limit": REST_LIMIT, "leakage_at_band_low": None}
    doc = worst[1]
    doc["at_rest"] = worst[0] <= REST_LIMIT
    doc["limit"] = REST_LIMIT
    return doc


def rest_warning(doc: dict, band_low_rad_s: float | None = None) -> str | None:
    """One line when :func:`end_of_record` says the record is not at rest, else None."""
    if doc.get("at_rest") is not False:
        return None
    name = doc.get("output")
    which = f"output {name!r}" if isinstance(name, str) else "the output"
    leak = doc.get("leakage_at_band_low")
    leak_text = (f"; expected leakage up to {100 * leak:.2g} % of |Y| at the band's low end "
                 f"{band_low_rad_s:g} rad/s" if leak is not None and band_low_rad_s else "")
    return (f"the record does not end at rest: {which} at its end is "
            f"{100 * doc['end_value_fraction']:.2g} % of its peak, its slope x 1 s "
            f"{100 * doc['end_slope_fraction_1s']:.2g} % (limit {100 * REST_LIMIT:g} %)"
            f"{leak_text}; lengthen the record or let the response settle")
