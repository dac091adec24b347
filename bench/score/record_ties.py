"""n/alpha of a recorded manoeuvre three ways, for checking one against another (issue 23).

1. The ``q+nz`` form's own ``k_n / b1`` (``bench.forms``: in the short-period approximation
   ``nz/alpha = k_n / b1``), in g/rad when the record's q is in rad/s and its nz in g.
2. The airspeed tie ``V / g x 1/T_theta2`` (MIL-STD-1797A 4.2.1.2's short-period relation,
   ``bench.score.n_alpha``), with V the mean of the record's airspeed column.
3. The regression of the record's nz on its alpha (``bench.study.harness.measured_n_alpha``'s
   least-squares slope of the perturbations; MIL-STD-1797A 4.2.1.2 allows n/alpha from measured
   normal load factor and angle of attack).

Each with its standard error where it has one (1: the fit's, propagated; 2: V held exact, the
fit's error of 1/T_theta2; 3: none reported, the slope of a transient).
"""

from __future__ import annotations

import math

import numpy as np

from bench.records.conventions import G0

__all__ = ["n_alpha_ties"]


def _slope(nz, alpha) -> float | None:
    """Least-squares slope of the nz perturbation on the alpha perturbation (from the first
    sample), None when not positive (as ``bench.study.harness.measured_n_alpha``)."""
    d_nz = np.asarray(nz, dtype=float) - float(nz[0])
    d_alpha = np.asarray(alpha, dtype=float) - float(alpha[0])
    denom = float(d_alpha @ d_alpha)
    if denom <= 0:
        return None
    return float(d_alpha @ d_nz) / denom


def n_alpha_ties(doc: dict, units_g_per_rad: bool, airspeed_m_s: float | None = None,
                 airspeed_source: str | None = None, nz=None, alpha_rad=None) -> dict | None:
    """The three n/alpha of a record's ``identify`` document ``doc`` (module docstring); None
    when none of them can be given."""
    est, se = doc.get("estimate", {}), doc.get("std_error", {})
    out: dict = {}
    if "n_alpha_per_rad" in est:
        out["form_k_n_over_b1"] = est["n_alpha_per_rad"]
        out["form_k_n_over_b1_std_error"] = se.get("n_alpha_per_rad")
        out["form_unit"] = "g/rad" if units_g_per_rad else (
            "the record's nz unit per (its q unit x s): declare --output-unit for g/rad")
    inv_t = est.get("inv_t_theta2_rad_s")
    if airspeed_m_s is not None and inv_t is not None and math.isfinite(inv_t):
        out["airspeed_m_s"] = float(airspeed_m_s)
        out["airspeed_source"] = airspeed_source
        out["airspeed_tie_g_per_rad"] = airspeed_m_s / G0 * inv_t
        e = se.get("inv_t_theta2_rad_s")
        out["airspeed_tie_std_error"] = (airspeed_m_s / G0 * e
                                         if e is not None and math.isfinite(e) else None)
    if nz is not None and alpha_rad is not None:
        out["record_slope_g_per_rad"] = _slope(nz, alpha_rad)
    return out or None
