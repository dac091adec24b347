"""Monte Carlo statistics of a case's runs against its truth (the documented ``stats`` block).

:data:`STAT_KEYS` are the quantities every study scores, reports and gates: the derived
quantities of :mod:`bench.loes` and the delay.
"""

from __future__ import annotations

import math

import numpy as np

from bench import forms

__all__ = ["STAT_KEYS", "TABLE2_KEYS", "case_stats", "std_rel_se", "finite", "clusters",
           "robust_std", "MAD_TO_STD", "COVERAGE_Z", "CLUSTER_GAP", "CLUSTER_MIN_FRACTION",
           "CLUSTER_MIN_SIZE"]

# the q form's (bench.forms): zeta, omega, tau (the seed paper's Table 2), then 1/T_theta2
STAT_KEYS = forms.get(forms.DEFAULT_FORM).scored_names
TABLE2_KEYS = forms.get(forms.DEFAULT_FORM).headline_names

MAD_TO_STD = 1.4826  # 1 / Phi^-1(3/4): the median absolute deviation of a normal is 0.6745 sigma
COVERAGE_Z = 1.96  # two-sided 95 % normal quantile (as the league's)
# clusters (:func:`clusters`): a gap wider than CLUSTER_GAP robust stds of the groups it parts,
# each group at least CLUSTER_MIN_FRACTION of the runs and CLUSTER_MIN_SIZE runs
CLUSTER_GAP = 4.0
CLUSTER_MIN_FRACTION = 0.10
CLUSTER_MIN_SIZE = 10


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


def robust_std(x) -> float:
    """``1.4826 x median(|x - median(x)|)``: the std of normal scatter, blind to a few outliers."""
    x = np.asarray(x, dtype=float)
    return float(MAD_TO_STD * np.median(np.abs(x - np.median(x)))) if len(x) else float("nan")


def clusters(values, gap=CLUSTER_GAP, min_fraction=CLUSTER_MIN_FRACTION,
             min_size=CLUSTER_MIN_SIZE) -> list[int]:
    """Sizes of the clusters the estimates ``values`` form, in increasing order of value; one
    entry (all of them) for a unimodal sample.

    The rule (deterministic, no random draw): sort the values; among the cuts that leave at
    least ``m = max(min_size, ceil(min_fraction n))`` values on each side, take the widest gap
    between neighbours and split each side the same way; the cut parts two clusters when its
    gap is wider than ``gap`` times the larger robust std (:func:`robust_std`) of the two
    groups beside it, otherwise those two groups are one. Measuring a gap against the spread of
    the groups it parts (not of the whole sample) finds well separated modes of any weights; a
    heavy tail is not a cluster, because a group cut out of a tail is itself widely spread, and
    runaways fewer than ``m`` never make one.
    """
    x = np.sort(finite(values))
    m = max(int(min_size), math.ceil(min_fraction * len(x)))
    return [len(g) for g in _split(x, m, gap)] if len(x) else []


def _split(x, m, gap) -> list[np.ndarray]:
    n = len(x)
    if n < 2 * m:
        return [x]
    gaps = np.diff(x)[m - 1:n - m]  # gap i parts x[:m + i] from x[m + i:]
    i = int(np.argmax(gaps))
    left, right = _split(x[:m + i], m, gap), _split(x[m + i:], m, gap)
    # the spread beside the gap: a side's own, or its cluster next to the gap where it has split
    spread = max(robust_std(left[-1]), robust_std(right[0]))
    if gaps[i] > gap * spread:
        return left + right
    return [*left[:-1], np.concatenate([left[-1], right[0]]), *right[1:]]


def _robust(x, se, x_paired, se_paired) -> dict:
    """The robust honesty figures of one quantity (module docstring)."""
    se_med = float(np.median(se)) if len(se) else None
    rstd = robust_std(x)
    if rstd <= 1e-12 * max(abs(float(np.median(x))), 1e-300):
        rstd = 0.0  # identical runs: rounding, not scatter
    covered = (np.abs(x_paired - np.mean(x)) <= COVERAGE_Z * se_paired) if len(se_paired) else None
    out = {"std_error_median": se_med, "robust_std": rstd,
           "error_bar_ratio_robust": rstd / se_med if se_med and rstd > 0 else None,
           "coverage_95": float(np.mean(covered)) if covered is not None else None}
    sizes = clusters(x)
    if len(sizes) > 1:
        out["clusters"] = sizes
    return out


def case_stats(runs: list[dict], truth: dict, bound: dict | None = None,
               band_bound: dict | None = None, form: forms.Form | None = None) -> dict:
    """Statistics of the converged runs of one case, per scored quantity of its form (``form``,
    else the one ``truth`` names, :func:`bench.forms.of`).

    Beside mean, std, bias, RMSE and mean reported standard error: ``error_bar_ratio`` = Monte
    Carlo std / mean reported standard error (1 for honest error bars), ``bias_in_se`` = bias
    divided by the standard error of the mean, std / sqrt(n), and where the record's Cramer-Rao
    bound ``bound`` is known, ``crlb_std`` and ``efficiency`` = CRLB std / Monte Carlo std, and
    the same from the in-band bound ``band_bound`` (``crlb_band_std``, ``band_efficiency``);
    then the robust figures of the module docstring.
    """
    bound, band_bound = bound or {}, band_bound or {}
    form = form or forms.of(truth)
    ok = [r for r in runs if r["converged"]]
    stats = {}
    for key in form.scored_names:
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
            **_robust(x, se, *_paired(ok, key)),
        }
    return stats


def _paired(runs, key) -> tuple[np.ndarray, np.ndarray]:
    """Estimates and standard errors of the runs that report both as finite numbers."""
    pairs = [(r["estimate"].get(key), r["std_error"].get(key)) for r in runs]
    pairs = [(x, s) for x, s in pairs if x is not None and s is not None and math.isfinite(x)
             and math.isfinite(s)]
    return (np.array([p[0] for p in pairs], dtype=float),
            np.array([p[1] for p in pairs], dtype=float))
