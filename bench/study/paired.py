"""Paired comparisons of two studies' runs on the same noise draws, and what a gate can see.

Run k of a record key draws its noise from ``SeedSequence([seed, crc32(record_key), k])``
(:func:`bench.noise.run_rng`), so a candidate and its baseline at the same seed estimate from the
same noisy records and their run-by-run estimates are correlated. The tests here use that pairing:

- std: the Pitman-Morgan test of equal variances on paired samples (Pitman 1939, Biometrika 31,
  9-12; Morgan 1939, Biometrika 31, 13-19): ``var(y) = c^2 var(x)`` exactly when
  ``cov(y + c x, y - c x) = 0``; in its robust form, the slope of ``y - c x`` on ``y + c x``
  tested with the HC4 heteroscedasticity-consistent standard error (Wilcox 2015, "Comparing the
  variances of two dependent variables", J. Stat. Distrib. Appl. 2:7; HC4: Cribari-Neto 2004,
  Comput. Stat. Data Anal. 45), which keeps its false alarms near nominal for heavy-tailed and
  heteroscedastic pairs where the plain test does not. Inverting the test in ``c`` gives the
  confidence bounds of the std ratio ``sd(y) / sd(x)``;
- mean: the paired t-test on the run-by-run differences (Student 1908; any text, e.g. Casella &
  Berger, Statistical Inference, 2nd ed., sec. 8.3 / 9.2);
- accepted fraction: McNemar's test of the discordant pairs, exact (binomial) form (McNemar 1947,
  Psychometrika 12; Agresti, Categorical Data Analysis, 3rd ed., sec. 11.1);
- the reported standard errors: the paired t-test of their run-by-run change.

Many figures are compared at once; :func:`holm` shares one family-wise false-alarm probability
over all of them (Holm 1979, "A simple sequentially rejective multiple test procedure", Scand. J.
Statist. 6, 65-70). :func:`detectable_std_ratio` and :func:`seeds_for` say what the gate can see:
the normal-theory variance of the log std ratio of ``n`` pairs with correlation ``rho``,
``var(log(s_y / s_x)) = (1 - rho^2) / (n - 1)`` (from ``var(log s^2) = 2 / (n - 1)`` and
``cov(log s_x^2, log s_y^2) = 2 rho^2 / (n - 1)``, the delta method on the bivariate normal's
sample covariance, Anderson, An Introduction to Multivariate Statistical Analysis, 3rd ed.,
sec. 4.2), scaled by ``(kurtosis - 1) / 2`` for heavier tails as
:func:`bench.score.stats.std_rel_se`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as st

__all__ = ["pitman_morgan", "std_ratio_bounds", "paired_mean", "mcnemar", "holm",
           "log_std_ratio_se", "detectable_std_ratio", "std_ratio_power", "seeds_for"]


def _pm_statistic(x, y, c: float) -> float:
    """HC4 t of the slope of ``y - c x`` on ``y + c x`` (0 exactly when sd(y) = c sd(x))."""
    u, v = y + c * x, y - c * x
    du, dv = u - u.mean(), v - v.mean()
    suu = float(du @ du)
    if suu == 0.0:
        return 0.0
    slope = float(du @ dv) / suu
    resid = dv - slope * du
    n = len(x)
    h = 1.0 / n + du**2 / suu
    delta = np.minimum(4.0, n * h / 2.0)  # HC4: p = 2 regression coefficients
    var = float(np.sum(du**2 * resid**2 / (1.0 - np.minimum(h, 1.0 - 1e-12)) ** delta)) / suu**2
    scale = max(float(np.max(np.abs(dv))), float(np.max(np.abs(du)))) / math.sqrt(suu)
    if var <= (1e-13 * scale) ** 2:  # y a multiple of x: the ratio is known without scatter
        return math.copysign(math.inf, slope) if abs(slope) > 1e-12 else 0.0
    return slope / math.sqrt(var)


def pitman_morgan(x, y) -> float:
    """Two-sided p-value of ``sd(y) = sd(x)`` for paired samples (robust Pitman-Morgan, HC4)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    t = _pm_statistic(x, y, 1.0)
    return 1.0 if t == 0 else float(min(1.0, 2.0 * st.t.sf(abs(t), len(x) - 2)))


def std_ratio_bounds(x, y, conf: float = 0.99) -> tuple[float, float]:
    """One-sided ``conf`` lower and upper bounds of ``sd(y) / sd(x)``, each by inverting the
    robust Pitman-Morgan test in the ratio (bisection in log ratio: the statistic falls from
    +inf at ratio 0 to -inf at ratio infinity)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    q = float(st.t.isf(1.0 - conf, len(x) - 2))
    sx, sy = float(np.std(x, ddof=1)), float(np.std(y, ddof=1))
    if sx == 0.0 or sy == 0.0:
        r = math.inf if sx == 0.0 and sy > 0 else 0.0 if sx > 0 else 1.0
        return r, r
    mid = math.log(sy / sx)

    def root(target, lo, hi):  # the ratio where the statistic crosses target
        for _ in range(44):
            m = 0.5 * (lo + hi)
            if _pm_statistic(x, y, math.exp(m)) > target:
                lo = m
            else:
                hi = m
        return math.exp(0.5 * (lo + hi))

    return root(q, mid - 20.0, mid), root(-q, mid, mid + 20.0)


def paired_mean(x, y, conf: float = 0.99) -> dict:
    """Paired t-test of ``mean(y - x) = 0``: the change, its two-sided p-value and its two-sided
    ``conf`` interval; ``p`` is None (no scatter) when every difference is the same."""
    d = np.asarray(y, float) - np.asarray(x, float)
    n, mean = len(d), float(np.mean(d))
    sd = float(np.std(d, ddof=1)) if n > 1 else 0.0
    if sd <= 1e-12 * max(abs(mean), float(np.max(np.abs(y))), 1e-300):
        return {"delta": mean, "p": None, "lo": mean, "hi": mean, "se": 0.0}
    se = sd / math.sqrt(n)
    t = mean / se
    half = float(st.t.isf((1.0 - conf) / 2.0, n - 1)) * se
    return {"delta": mean, "p": float(min(1.0, 2.0 * st.t.sf(abs(t), n - 1))),
            "lo": mean - half, "hi": mean + half, "se": se}


def mcnemar(old, new) -> dict:
    """Exact McNemar test of paired booleans (accepted in the baseline, in the result): ``lost``
    runs accepted before and refused now, ``gained`` the reverse, two-sided binomial p-value
    (None when no run changed)."""
    old, new = np.asarray(old, bool), np.asarray(new, bool)
    lost, gained = int(np.sum(old & ~new)), int(np.sum(~old & new))
    p = (None if lost + gained == 0
         else float(st.binomtest(lost, lost + gained, 0.5).pvalue))
    return {"lost": lost, "gained": gained, "p": p}


def holm(pvalues) -> list[float]:
    """Holm's step-down adjusted p-values (Holm 1979): reject figure i at family-wise level
    alpha exactly when its adjusted p-value is at most alpha."""
    p = np.asarray(pvalues, float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return [float(a) for a in adjusted]


def log_std_ratio_se(n_new: int, n_old: int, rho: float = 0.0,
                     kurtosis: float | None = None) -> float:
    """Normal-theory standard error of ``log(s_new / s_old)``: ``n`` pairs with correlation
    ``rho`` (paired, ``n_new = n_old``), or two independent samples (``rho`` 0), scaled by
    ``(kurtosis - 1) / 2`` (floored at the normal 3)."""
    k = max((kurtosis or 3.0) - 1.0, 2.0) / 2.0
    n_pair = min(n_new, n_old)
    var = k * (0.5 / max(n_new - 1, 1) + 0.5 / max(n_old - 1, 1)
               - min(rho * rho, 1.0) / max(n_pair - 1, 1))
    return math.sqrt(max(var, 0.0))


def _threshold(se: float, df: int, alpha_figure: float, margin: float, conf: float) -> float:
    """The log std ratio beyond which the gate says "worse": significant at ``alpha_figure``
    (two-sided) and its ``conf`` lower bound above ``margin``."""
    t_sig = float(st.t.isf(alpha_figure / 2.0, max(df, 1)))
    t_conf = float(st.t.isf(1.0 - conf, max(df, 1)))
    return max(t_sig * se, math.log(margin) + t_conf * se)


def std_ratio_power(ratio: float, n_new: int, n_old: int, rho: float = 0.0,
                    kurtosis: float | None = None, alpha_figure: float = 0.01,
                    margin: float = 1.05, conf: float = 0.99) -> float:
    """Probability that the gate flags a true std ratio ``ratio`` as worse (normal theory)."""
    se = log_std_ratio_se(n_new, n_old, rho, kurtosis)
    thr = _threshold(se, min(n_new, n_old) - 2, alpha_figure, margin, conf)
    if se == 0.0:
        return 1.0 if math.log(ratio) > thr else 0.0
    return float(st.norm.cdf((math.log(ratio) - thr) / se))


def detectable_std_ratio(n_new: int, n_old: int, rho: float = 0.0,
                         kurtosis: float | None = None, alpha_figure: float = 0.01,
                         margin: float = 1.05, conf: float = 0.99, power: float = 0.8) -> float:
    """The smallest std ratio the gate flags as worse with probability ``power``."""
    se = log_std_ratio_se(n_new, n_old, rho, kurtosis)
    thr = _threshold(se, min(n_new, n_old) - 2, alpha_figure, margin, conf)
    return math.exp(thr + float(st.norm.isf(1.0 - power)) * se)


def seeds_for(ratio: float, rho: float = 0.0, kurtosis: float | None = None,
              alpha_figure: float = 0.01, margin: float = 1.05, conf: float = 0.99,
              power: float = 0.8, n_max: int = 100_000) -> int | None:
    """The fewest seeds (the same in result and baseline) at which a std ratio ``ratio`` is
    flagged with probability ``power``; None when ``ratio`` is within the practical margin or
    needs more than ``n_max``."""
    if ratio <= margin:
        return None

    def seen(n):
        return detectable_std_ratio(n, n, rho, kurtosis, alpha_figure, margin, conf,
                                    power) <= ratio

    if not seen(n_max):
        return None
    lo, hi = 3, n_max  # detectable ratio falls with n: bisection for the first n that sees it
    while lo < hi:
        mid = (lo + hi) // 2
        if seen(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo
