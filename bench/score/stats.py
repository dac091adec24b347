"""Monte Carlo statistics of a case's runs against its truth (the documented ``stats`` block).

:data:`STAT_KEYS` are the quantities every study scores, reports and gates: the derived
quantities of :mod:`bench.loes` and the delay.
"""

from __future__ import annotations

import math

import numpy as np

from bench import loes

__all__ = ["STAT_KEYS", "TABLE2_KEYS", "case_stats", "std_rel_se", "finite"]

# zeta, omega, tau (the three the seed paper's Table 2 reports), then 1/T_theta2
STAT_KEYS = (*loes.DERIVED[:2], "tau_s", *loes.DERIVED[2:])
TABLE2_KEYS = STAT_KEYS[:3]


def finite(values) -> np.ndarray:
    """The finite numbers among ``values`` (``None`` and NaN dropped), as a float array."""
    return np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def std_rel_se(kurtosis: float | None, n: int) -> float:
    """Relative standard error of a sample standard deviation of ``n`` runs,
    ``sqrt((kurtosis - 1) / (4 (n - 1)))``: ``1 / sqrt(2 (n - 1))`` for normal scatter (kurtosis
    3, also the floor), more for heavy tails (first-order, var(s^2) = sigma^4 (kurtosis - 1) / n).
    """
    kurt = kurtosis or 3.0
    return math.sqrt(max(kurt - 1.0, 2.0) / (4.0 * max(n - 1, 1)))


def case_stats(runs: list[dict], truth: dict, bound: dict | None = None,
               band_bound: dict | None = None) -> dict:
    """Statistics of the converged runs of one case, per quantity of :data:`STAT_KEYS`.

    Beside mean, std, bias, RMSE and mean reported standard error: ``error_bar_ratio`` = Monte
    Carlo std / mean reported standard error (1 for honest error bars), ``bias_in_se`` = bias
    divided by the standard error of the mean, std / sqrt(n), and where the record's Cramer-Rao
    bound ``bound`` is known, ``crlb_std`` and ``efficiency`` = CRLB std / Monte Carlo std, and
    the same from the in-band bound ``band_bound`` (``crlb_band_std``, ``band_efficiency``).
    """
    bound, band_bound = bound or {}, band_bound or {}
    ok = [r for r in runs if r["converged"]]
    stats = {}
    for key in STAT_KEYS:
        x = finite(r["estimate"].get(key) for r in ok)
        se = finite(r["std_error"].get(key) for r in ok)
        n = len(x)
        if n == 0:
            stats[key] = {"mean": None, "std": None, "bias": None, "rmse": None,
                          "std_error_mean": None, "n": 0,
                          "reason": (f"none of {len(runs)} runs converged" if not ok else
                                     f"no finite {key} among {len(ok)} converged runs")}
            continue
        t = truth[key]
        std = float(np.std(x, ddof=1)) if n > 1 else 0.0
        if std <= 1e-12 * max(abs(float(np.mean(x))), 1e-300):
            std = 0.0  # identical runs (a noise-free record): rounding, not scatter
        se_mean = float(np.mean(se)) if len(se) else None
        bias = float(np.mean(x) - t)
        q1, med, q3 = (float(v) for v in np.percentile(x, [25, 50, 75]))
        kurt = float(np.mean((x - x.mean()) ** 4) / std**4) if n > 3 and std > 0 else None
        stats[key] = {
            "mean": float(np.mean(x)), "std": std, "bias": bias, "median": med, "iqr": q3 - q1,
            "rmse": float(np.sqrt(np.mean((x - t) ** 2))), "std_error_mean": se_mean,
            "error_bar_ratio": std / se_mean if se_mean and std > 0 else None,
            "bias_in_se": bias / (std / math.sqrt(n)) if std > 0 else None,
            "n": n, "kurtosis": kurt,
            "crlb_std": bound.get(key),
            "efficiency": bound[key] / std if bound.get(key) and std > 0 else None,
            "crlb_band_std": band_bound.get(key),
            "band_efficiency": (band_bound[key] / std if band_bound.get(key) and std > 0
                                else None),
        }
    return stats
