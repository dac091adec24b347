"""Regression gate: compare a study's per-case statistics with a committed baseline.

Each case of the baseline is matched by its ``params``. Per parameter (zeta, omega, tau,
1/T_theta2) the gate compares |bias|, std, RMSE and the error-bar ratio's distance from 1, and per
case the converged fraction. Each figure is a one-sided test per direction (worse, better) of
"the result's runs and the baseline's runs come from the same distribution", at both seed counts:

- std: the F-test of two variances, F = s_new^2 / s_old^2 ~ F(d_new, d_old) (NIST/SEMATECH
  e-Handbook of Statistical Methods, sec. 1.3.5.9), its degrees of freedom
  ``d = 2 (n - 1) / (kurtosis - 1)`` from the pooled kurtosis (floored at the normal 3, so
  ``d = n - 1`` for normal scatter): the kurtosis-adjusted F-test (Box 1953, Biometrika 40;
  Shoemaker 2003, Am. Stat. 57(2)), as :func:`bench.score.stats.std_rel_se` has it; a fit that now
  and then runs away has heavy tails and needs the adjustment;
- |bias|: Welch's t-test of two means, standard error ``sqrt(s1^2/n1 + s2^2/n2)`` with the
  Welch-Satterthwaite degrees of freedom (Welch 1947, Biometrika 34);
- RMSE: a z-test with the delta-method standard error of sqrt(mean squared error),
  ``sqrt(((kurtosis - 1) s^4 + 4 b^2 s^2) / n) / (2 RMSE)`` (Casella & Berger, Statistical
  Inference, 2nd ed., sec. 5.5.4);
- error-bar ratio r (Monte Carlo std / mean reported standard error): a z-test of |r - 1| with the
  std's relative standard error (the mean reported error scatters far less than the std);
- converged fraction: Fisher's exact test of the 2 x 2 table (Agresti, Categorical Data
  Analysis, 3rd ed., sec. 3.5); a case that converged before and no longer does is "new failure".

False alarms: ``alpha`` (1 %) per compared quantity and direction. A compared quantity is a
case's converged fraction, or one parameter of a case, whose figures (|bias|, std, RMSE, error-bar
ratio) share its ``alpha`` by Bonferroni (``alpha / m`` each, m the figures compared). A study of
Q such quantities with seed noise therefore fails a rerun with other seeds with a probability of
at most ``Q alpha``. A change must also exceed ``rel_floor`` (2 %) of the baseline's value, so
noise-free cases (std 0, every run alike) compare their last digits to that floor only. The table's
``tolerance`` is the change in the worse direction that the test would flag, in the figure's
units. Results of another scenario, digest or schema version, or with fewer seeds than the
baseline (unless ``allow_fewer_seeds``), are not comparable (exit 2), never silently compared.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from scipy import stats as st

from bench import forms
from bench.errors import BenchError
from bench.score.stats import std_rel_se

__all__ = ["GateError", "compare", "baseline_document", "load_result", "load_baseline",
           "check_document", "format_table", "ALPHA", "REL_FLOOR"]

ALPHA = 0.01  # false-alarm probability per compared quantity and direction
REL_FLOOR = 0.02


class GateError(BenchError, ValueError):
    """A result and a baseline cannot be compared (exit 2)."""


def load_result(path) -> dict:
    """A ``run --json`` document from a file or a study folder (its results.json)."""
    path = Path(path)
    return _load_document(path / "results.json" if path.is_dir() else path, "result")


def load_baseline(path) -> dict:
    """A baseline file (``check --update`` writes them), its shape checked."""
    return _load_document(Path(path), "baseline")


def _load_document(path: Path, what: str) -> dict:
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise GateError(f"{path}: no such {what} file") from None
    except json.JSONDecodeError as exc:
        raise GateError(f"{path}: not a JSON {what} document ({exc})") from None
    except OSError as exc:
        raise GateError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    check_document(doc, path, what)
    return doc


def check_document(doc, path, what: str) -> None:
    """The fields the gate reads, checked: one line naming the file and the first bad field."""
    def bad(field, rule):
        raise GateError(f"{path}: {field}: {rule} (not a loes-bench {what} document)")

    if not isinstance(doc, dict):
        bad("(top level)", "must be a JSON object")
    if not isinstance(doc.get("cases"), list):
        bad("cases", "must be a list of cases")
    for i, c in enumerate(doc["cases"]):
        if not isinstance(c, dict):
            bad(f"cases[{i}]", "must be an object")
        if not isinstance(c.get("params"), dict):
            bad(f"cases[{i}].params", "must be an object of case parameters")
        for field in ("runs", "converged"):
            if isinstance(c.get(field), bool) or not isinstance(c.get(field), int) \
                    or c[field] < 0:
                bad(f"cases[{i}].{field}", "must be an integer >= 0")
        if c["converged"] > c["runs"]:
            bad(f"cases[{i}].converged", f"must be at most runs ({c['runs']})")
        stats, keys = c.get("stats"), quantities(c)
        if not isinstance(stats, dict) or not all(isinstance(stats.get(k), dict) for k in keys):
            bad(f"cases[{i}].stats", f"must hold an object for each of {', '.join(keys)}")
        for key in keys:
            for field in _STAT_FIELDS:
                value = stats[key].get(field)
                if value is not None and (isinstance(value, bool)
                                          or not isinstance(value, int | float)):
                    bad(f"cases[{i}].stats.{key}.{field}", "must be a number or null")


def quantities(case: dict) -> tuple[str, ...]:
    """What the gate compares of a case: its form's scored quantities (``bench.forms``; the
    form a result's truth or a baseline's case names, the q form where none is named)."""
    truth = case.get("truth") if isinstance(case.get("truth"), dict) else {}
    return forms.of({"form": case.get("form") or truth.get("form")}).scored_names


# the statistics the gate reads (and a baseline holds) per parameter
_STAT_FIELDS = ("mean", "std", "bias", "rmse", "error_bar_ratio", "n", "kurtosis")


def baseline_document(result: dict) -> dict:
    """The part of a result the gate compares (what a baseline file holds)."""
    cases = []
    for c in result["cases"]:
        form = (c.get("truth") or {}).get("form")
        cases.append({"params": c["params"], **({"form": form} if form else {}),
                      "runs": c["runs"], "converged": c["converged"],
                      "stats": {k: {f: c["stats"][k].get(f) for f in _STAT_FIELDS}
                                for k in quantities(c)}})
    return {"schema_version": result["schema_version"], "scenario": result["scenario"],
            "scenario_digest": result["scenario_digest"], "seeds": result.get("seeds"),
            "tolerance": {"alpha": ALPHA, "rel_floor": REL_FLOOR}, "cases": cases}


def _key(params) -> str:
    return json.dumps(params, sort_keys=True)


def _seeds(doc) -> int:
    """The seeds per case a document was made with (its ``seeds``, else its largest case)."""
    seeds = doc.get("seeds")
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        return seeds
    return max((c["runs"] for c in doc["cases"]), default=0)


def _check_comparable(result, baseline, where, allow_fewer_seeds):
    for field in ("schema_version", "scenario", "scenario_digest"):
        if result.get(field) != baseline.get(field):
            raise GateError(f"{where}: not comparable: {field} is {result.get(field)!r} in the "
                            f"result, {baseline.get(field)!r} in the baseline")
    n_new, n_old = _seeds(result), _seeds(baseline)
    if n_new < n_old and not allow_fewer_seeds:
        raise GateError(f"{where}: not comparable: seeds: the result has {n_new} seeds, the "
                        f"baseline {n_old}; rerun with --seeds {n_old} (or pass "
                        "--allow-fewer-seeds for the wider tolerances of fewer seeds)")


def _row(name, new, old, p_worse, p_better, tol, alpha, lower_is_better=True):
    """A figure's verdict: significant at ``alpha`` and beyond the relative floor."""
    delta = (new - old) if lower_is_better else (old - new)  # > 0: worse
    floor = REL_FLOOR * abs(old)
    verdict = ("worse" if p_worse < alpha and delta > floor
               else "better" if p_better < alpha and -delta > floor else "same")
    return {"metric": name, "baseline": old, "result": new, "tolerance": max(tol, floor),
            "p": min(p_worse, p_better), "alpha": alpha, "verdict": verdict}


def _exact(delta):
    """p-values of a change without seed noise (every run alike): any change is real."""
    return (0.0 if delta > 0 else 1.0), (0.0 if delta < 0 else 1.0)


def _z_test(name, new, old, se, alpha, lower_is_better=True):
    delta = (new - old) if lower_is_better else (old - new)
    if se <= 0:
        return _row(name, new, old, *_exact(delta), 0.0, alpha, lower_is_better)
    z = delta / se
    return _row(name, new, old, float(st.norm.sf(z)), float(st.norm.cdf(z)),
                float(st.norm.isf(alpha)) * se, alpha, lower_is_better)


def _welch_test(name, new, old, s_new, n_new, s_old, n_old, alpha):
    """|bias| (lower is better): Welch's t with the Welch-Satterthwaite degrees of freedom."""
    v_new, v_old = s_new**2 / n_new, s_old**2 / n_old
    delta = new - old
    if v_new + v_old <= 0:
        return _row(name, new, old, *_exact(delta), 0.0, alpha)
    se = math.sqrt(v_new + v_old)
    df = (v_new + v_old) ** 2 / (v_new**2 / (n_new - 1) + v_old**2 / (n_old - 1))
    t = delta / se
    return _row(name, new, old, float(st.t.sf(t, df)), float(st.t.cdf(t, df)),
                float(st.t.isf(alpha, df)) * se, alpha)


def _f_test(name, s_new, n_new, s_old, n_old, kurtosis, alpha):
    """std (lower is better): F = s_new^2 / s_old^2 with kurtosis-adjusted degrees of freedom."""
    if s_new == 0 or s_old == 0:
        return _row(name, s_new, s_old, *_exact(s_new - s_old), 0.0, alpha)
    d_new = 1.0 / (2.0 * std_rel_se(kurtosis, n_new) ** 2)  # 2 (n - 1) / (kurtosis - 1)
    d_old = 1.0 / (2.0 * std_rel_se(kurtosis, n_old) ** 2)
    f = (s_new / s_old) ** 2
    tol = s_old * (math.sqrt(float(st.f.isf(alpha, d_new, d_old))) - 1.0)
    return _row(name, s_new, s_old, float(st.f.sf(f, d_new, d_old)),
                float(st.f.cdf(f, d_new, d_old)), tol, alpha)


def _fisher_test(new, old, alpha):
    """Converged fraction (higher is better): Fisher's exact test of the 2 x 2 table."""
    c_new, r_new, c_old, r_old = new["converged"], new["runs"], old["converged"], old["runs"]
    p_new, p_old = c_new / max(r_new, 1), c_old / max(r_old, 1)
    if min(r_new, r_old) == 0:
        return None

    def p_less(c):
        return float(st.fisher_exact([[c, r_new - c], [c_old, r_old - c_old]],
                                     alternative="less").pvalue)

    flagged = next((c for c in range(r_new, -1, -1) if c / r_new < p_old and p_less(c) < alpha),
                   None)  # the most converged runs the test would call worse
    tol = p_old - flagged / r_new if flagged is not None else p_old
    p_more = float(st.fisher_exact([[c_new, r_new - c_new], [c_old, r_old - c_old]],
                                   alternative="greater").pvalue)
    return _row("converged fraction", p_new, p_old, p_less(c_new), p_more, tol, alpha,
                lower_is_better=False)


def _pooled_kurtosis(sn, so):
    pairs = [(s.get("kurtosis"), s.get("n") or 0) for s in (sn, so)]
    pairs = [(k, n) for k, n in pairs if k is not None and n > 0]
    if not pairs:
        return None
    return sum(k * n for k, n in pairs) / sum(n for _, n in pairs)


def _quantity_rows(key, sn, so, n_new, n_old, alpha) -> list[dict]:
    """The figures of one parameter of a case, sharing ``alpha`` by Bonferroni."""
    std_n, std_o = sn.get("std"), so.get("std")
    if std_n is None or std_o is None or min(n_new, n_old) < 2:
        return []  # fewer than two converged runs: no scatter to test against
    rn, ro = sn.get("error_bar_ratio"), so.get("error_bar_ratio")
    have_ratio = rn is not None and ro is not None
    a = alpha / (4 if have_ratio else 3)
    kurt = _pooled_kurtosis(sn, so)
    rows = [_welch_test(f"{key} |bias|", abs(sn["bias"]), abs(so["bias"]), std_n, n_new,
                        std_o, n_old, a),
            _f_test(f"{key} std", std_n, n_new, std_o, n_old, kurt, a)]

    def rmse_se(s, n):
        k = max(s.get("kurtosis") or 3.0, 3.0)
        var = ((k - 1.0) * s["std"] ** 4 + 4.0 * s["bias"] ** 2 * s["std"] ** 2) / n
        return math.sqrt(var) / (2.0 * s["rmse"]) if s["rmse"] else 0.0

    rows.append(_z_test(f"{key} rmse", sn["rmse"], so["rmse"],
                        math.hypot(rmse_se(sn, n_new), rmse_se(so, n_old)), a))
    if have_ratio:
        se = math.hypot(rn * std_rel_se(sn.get("kurtosis"), n_new),
                        ro * std_rel_se(so.get("kurtosis"), n_old))
        rows.append(_z_test(f"{key} |error-bar ratio - 1|", abs(rn - 1), abs(ro - 1), se, a))
    return rows


def _case_rows(new, old, alpha) -> list[dict]:
    if old["converged"] > 0 and new["converged"] == 0:
        return [{"metric": "converged", "baseline": old["converged"], "result": 0,
                 "tolerance": 0, "p": None, "alpha": None, "verdict": "new failure"}]
    rows = [_fisher_test(new, old, alpha)]
    for key in quantities(new):
        sn, so = new["stats"].get(key, {}), old["stats"].get(key, {})
        rows += _quantity_rows(key, sn, so, sn.get("n") or new["converged"],
                               so.get("n") or old["converged"], alpha)
    return [r for r in rows if r is not None]


def compare(result: dict, baseline: dict, where: str = "baseline", alpha: float = ALPHA,
            allow_fewer_seeds: bool = False) -> list[dict]:
    """Rows ``{case, metric, baseline, result, tolerance, p, alpha, verdict}`` for every compared
    figure; ``alpha`` is the false-alarm probability per compared quantity and direction."""
    if not 0 < alpha < 1:
        raise GateError(f"--alpha: must lie in (0, 1), got {alpha}")
    _check_comparable(result, baseline, where, allow_fewer_seeds)
    by_key = {_key(c["params"]): c for c in result["cases"]}
    rows = []
    for old in baseline["cases"]:
        label = ", ".join(f"{k}={v}" for k, v in old["params"].items()) or "base"
        new = by_key.get(_key(old["params"]))
        if new is None:
            rows.append({"case": label, "metric": "case", "baseline": None, "result": None,
                         "tolerance": None, "p": None, "alpha": None, "verdict": "missing"})
            continue
        rows += [{"case": label, **r} for r in _case_rows(new, old, alpha)]
    return rows


def format_table(rows, only_changes=True) -> str:
    """A readable table of the gate's rows (by default only those not 'same')."""
    shown = [r for r in rows if not only_changes or r["verdict"] != "same"]
    if not shown:
        return "regression gate: every compared figure is within tolerance"

    def f(x):
        return "" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)

    lines = [f"{'verdict':12s} {'case':48s} {'metric':30s} {'baseline':>10s} {'result':>10s} "
             f"{'tolerance':>10s} {'p':>9s}"]
    for r in shown:
        lines.append(f"{r['verdict']:12s} {r['case'][:48]:48s} {r['metric'][:30]:30s} "
                     f"{f(r['baseline']):>10s} {f(r['result']):>10s} {f(r['tolerance']):>10s} "
                     f"{f(r.get('p')):>9s}")
    return "\n".join(lines)
