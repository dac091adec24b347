"""Regression gate: compare a study's runs and statistics with a committed baseline.

Each case of the baseline is matched by its ``params``; the quantities compared are the keys of
the baseline case's ``stats`` (each form's own, :func:`compare` ``quantities`` to choose), never a
fixed list. A baseline keeps, beside each case's statistics, every run's estimates and standard
errors with its run index, acceptance and the case's record key (:func:`baseline_document`).

**Paired comparison** (the result and the baseline drew the same noise: the same base ``seed``,
record key and run indices; :func:`bench.noise.run_rng`). A quantity whose runs are bit-identical
is "same" at once. Otherwise, over the runs accepted in both, :mod:`bench.study.paired`: the std by
the robust Pitman-Morgan test (HC4, Wilcox 2015), |bias| and the mean reported standard error by
the paired t-test (the latter worse when the error-bar ratio moves away from 1), the accepted
fraction by McNemar's exact test; each row reports the run-by-run correlation. RMSE follows from
bias and std and is not compared again.

**Independent comparison** (other seeds or record keys, or a baseline without runs): the two
samples' summaries, as before:

- std: the F-test of two variances, F = s_new^2 / s_old^2 ~ F(d_new, d_old) (NIST/SEMATECH
  e-Handbook of Statistical Methods, sec. 1.3.5.9), its degrees of freedom
  ``d = 2 (n - 1) / (kurtosis - 1)`` from the pooled kurtosis (floored at the normal 3, so
  ``d = n - 1`` for normal scatter): the kurtosis-adjusted F-test (Box 1953, Biometrika 40;
  Shoemaker 2003, Am. Stat. 57(2)), as :func:`bench.score.stats.std_rel_se` has it;
- |bias|: Welch's t-test of two means, standard error ``sqrt(s1^2/n1 + s2^2/n2)`` with the
  Welch-Satterthwaite degrees of freedom (Welch 1947, Biometrika 34);
- RMSE: a z-test with the delta-method standard error of sqrt(mean squared error),
  ``sqrt(((kurtosis - 1) s^4 + 4 b^2 s^2) / n) / (2 RMSE)`` (Casella & Berger, Statistical
  Inference, 2nd ed., sec. 5.5.4);
- error-bar ratio r (Monte Carlo std / mean reported standard error): a z-test of |r - 1| with the
  std's relative standard error (the mean reported error scatters far less than the std);
- converged fraction: Fisher's exact test of the 2 x 2 table (Agresti, Categorical Data
  Analysis, 3rd ed., sec. 3.5).

A case that had accepted runs and has none is "new failure"; a baseline case or quantity the
result lacks is "missing".

**False alarms**: one ``alpha`` (1 %) for the whole gate, shared over every compared figure with
seed noise by Holm's step-down procedure on the two-sided p-values (Holm 1979, Scand. J. Statist.
6). A figure without seed noise (every run alike, or every run-by-run difference alike) is
compared exactly. A significant change is "worse" or "better" only beyond a practical margin:
paired, the std ratio's 99 % bound beyond ``margin`` (1.05), the |bias| and the mean standard
error changes' 99 % bounds beyond ``margin - 1`` of the baseline's RMSE and mean standard
error; independent, and for exact figures, ``rel_floor`` (2 %) of the baseline's value. The
table's ``tolerance`` is the change in the worse direction that the gate flags at the strictest
Holm level ``alpha / m``.
:func:`assess` also says, per case and quantity, the smallest std ratio the gate flags with 80 %
power (``sensitivity``). Results of another scenario, digest or schema version, or with fewer
seeds than the baseline (unless ``allow_fewer_seeds``), are not comparable (exit 2), never
silently compared.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy import stats as st

from bench.errors import BenchError
from bench.score.stats import std_rel_se
from bench.study import paired
from bench.study.results import study_runs
from bench.study.store import STORE_NAME, Store, StoreError

__all__ = ["GateError", "assess", "compare", "baseline_document", "load_result",
           "load_baseline", "check_document", "format_table", "format_sensitivity",
           "seeds_needed", "format_seeds_needed", "quantities_of", "attach_runs", "per_run_block",
           "pairing",
           "ALPHA", "REL_FLOOR", "MARGIN", "CONF", "POWER"]

ALPHA = 0.01  # family-wise false-alarm probability of the whole gate (Holm)
REL_FLOOR = 0.02  # independent and exact figures: a change must exceed 2 % of the baseline's
MARGIN = 1.05  # paired: the std ratio's CONF bound must lie beyond 1.05 (bias, ratio: 5 %)
CONF = 0.99  # the confidence of the bounds the practical margin is checked with
POWER = 0.8  # the power at which the gate states the smallest change it sees


class GateError(BenchError, ValueError):
    """A result and a baseline cannot be compared (exit 2)."""


def load_result(path) -> dict:
    """A ``run --json`` document from a file or a study folder (its results.json, and each
    case's runs from the folder's store, for the paired comparison)."""
    path = Path(path)
    if not path.is_dir():
        return _load_document(path, "result")
    doc = _load_document(path / "results.json", "result")
    if (path / STORE_NAME).exists():
        try:
            with Store.open_existing(path) as store:
                attach_runs(doc, store)
        except StoreError as exc:
            raise GateError(f"{path / STORE_NAME}: cannot read the runs ({exc})") from None
    return doc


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


def _number(value) -> float | None:
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def per_run_block(runs: list[dict], quantities) -> dict:
    """A case's ``per_run`` block from its run rows (:meth:`bench.study.store.Store.runs`): run
    index, accepted (a row without ``accepted`` counts as accepted when converged), refusal,
    and the estimate and standard error of each quantity (null where not a finite number)."""
    return {"run_index": [r["run_index"] for r in runs],
            "accepted": [bool(r.get("accepted", r["converged"])) for r in runs],
            "refusal": [r.get("refusal") for r in runs],
            "estimate": {q: [_number(r["estimate"].get(q)) for r in runs] for q in quantities},
            "std_error": {q: [_number(r["std_error"].get(q)) for r in runs]
                          for q in quantities}}


def attach_runs(doc: dict, store: Store) -> None:
    """Each case of ``doc`` gains its ``record_key`` and ``per_run`` block (the quantities of
    its ``stats``) from the study's runs in ``store``."""
    by_key = {_key(c["params"]): c for c in doc["cases"]}
    for case in store.cases():
        target = by_key.get(_key(case["params"]))
        if target is not None:
            target["record_key"] = case["record_key"]
            target["per_run"] = per_run_block(study_runs(store, case["case_index"]),
                                              quantities_of(target))


def quantities_of(case: dict) -> list[str]:
    """The quantities a case's ``stats`` hold (each an object of statistics)."""
    return [k for k, v in case.get("stats", {}).items() if isinstance(v, dict)]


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
        stats = c.get("stats")
        if not isinstance(stats, dict) or not any(isinstance(v, dict) for v in stats.values()):
            bad(f"cases[{i}].stats", "must hold an object of statistics for each quantity")
        for key in quantities_of(c):
            block = stats[key]
            for field in _STAT_FIELDS:
                value = block.get(field)
                if value is not None and (isinstance(value, bool)
                                          or not isinstance(value, int | float)):
                    bad(f"cases[{i}].stats.{key}.{field}", "must be a number or null")
        if "per_run" in c:
            _check_per_run(c["per_run"], f"cases[{i}].per_run", bad)


def _check_per_run(block, where, bad) -> None:
    if not isinstance(block, dict) or not isinstance(block.get("run_index"), list):
        bad(f"{where}.run_index", "must be a list of run indices")
    n = len(block["run_index"])
    if not all(isinstance(k, int) and not isinstance(k, bool) and k >= 0
               for k in block["run_index"]):
        bad(f"{where}.run_index", "must hold integers >= 0")
    acc = block.get("accepted")
    if not isinstance(acc, list) or len(acc) != n or not all(isinstance(a, bool) for a in acc):
        bad(f"{where}.accepted", f"must be a list of {n} booleans")
    for part in ("estimate", "std_error"):
        values = block.get(part)
        if not isinstance(values, dict):
            bad(f"{where}.{part}", "must be an object of lists per quantity")
        for q, xs in values.items():
            if not isinstance(xs, list) or len(xs) != n or not all(
                    x is None or (isinstance(x, int | float) and not isinstance(x, bool))
                    for x in xs):
                bad(f"{where}.{part}.{q}", f"must be a list of {n} numbers or nulls")


# the statistics the gate reads (and a baseline holds) per quantity
_STAT_FIELDS = ("mean", "std", "bias", "rmse", "error_bar_ratio", "n", "kurtosis")


def baseline_document(result: dict, quantities=None) -> dict:
    """The part of a result the gate compares (what a baseline file holds): per case its
    statistics of ``quantities`` (default: every quantity of the case's ``stats``) and, when the
    result has them, its record key and runs."""
    cases = []
    for c in result["cases"]:
        qs = [q for q in (quantities or quantities_of(c)) if q in c["stats"]]
        case = {"params": c["params"], "runs": c["runs"], "converged": c["converged"],
                "stats": {k: {f: c["stats"][k].get(f) for f in _STAT_FIELDS} for k in qs}}
        form = (c.get("truth") or {}).get("form")
        if form:
            case["form"] = form
        if "refused" in c:
            case["refused"] = c["refused"]
        if "per_run" in c:
            pr = c["per_run"]
            case["record_key"] = c.get("record_key")
            case["per_run"] = {
                "run_index": pr["run_index"], "accepted": pr["accepted"],
                "refusal": pr.get("refusal", [None] * len(pr["run_index"])),
                "estimate": {q: pr["estimate"][q] for q in qs if q in pr["estimate"]},
                "std_error": {q: pr["std_error"][q] for q in qs if q in pr["std_error"]}}
        cases.append(case)
    return {"schema_version": result["schema_version"], "scenario": result["scenario"],
            "scenario_digest": result["scenario_digest"], "seed": result.get("seed"),
            "seeds": result.get("seeds"),
            "tolerance": {"alpha": ALPHA, "rel_floor": REL_FLOOR, "margin": MARGIN,
                          "conf": CONF, "family": "Holm"},
            "cases": cases}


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


# --- a compared figure, before the family-wise decision (_decide) -------------------------


def _figure(metric, new, old, p, direction, practical, tol, test, pairing, **extra) -> dict:
    """One compared figure: ``p`` two-sided (None: no seed noise, compared exactly),
    ``direction`` of the change ("worse", "better" or None), ``practical`` whether the change
    is beyond the practical margin in that direction, ``tol(alpha_figure)`` its tolerance."""
    return {"metric": metric, "baseline": old, "result": new, "p": p, "test": test,
            "pairing": pairing, **extra, "_direction": direction, "_practical": practical,
            "_tol": tol}


def _independent(metric, new, old, p_worse, p_better, tol, test, lower_is_better=True):
    """A figure of the independent comparison from its one-sided p-values (both None: no seed
    noise, compared exactly); ``tol(a)`` the change flagged at one-sided level ``a``."""
    delta = (new - old) if lower_is_better else (old - new)  # > 0: worse
    floor = REL_FLOOR * abs(old)
    exact = p_worse is None
    direction = "worse" if delta > 0 else "better" if delta < 0 else None
    p = None if exact else float(min(1.0, 2.0 * min(p_worse, p_better)))
    return _figure(metric, new, old, p, direction, abs(delta) > floor,
                   lambda a: max(tol(a / 2.0), floor), test, "independent")


def _exact_tol(_a):
    return 0.0


def _z_test(name, new, old, se, lower_is_better=True):
    delta = (new - old) if lower_is_better else (old - new)
    if se <= 0:
        return _independent(name, new, old, None, None, _exact_tol, "exact (no scatter)",
                            lower_is_better)
    z = delta / se
    return _independent(name, new, old, float(st.norm.sf(z)), float(st.norm.cdf(z)),
                        lambda a: float(st.norm.isf(a)) * se, "z (delta method)",
                        lower_is_better)


def _welch_test(name, new, old, s_new, n_new, s_old, n_old):
    """|bias| (lower is better): Welch's t with the Welch-Satterthwaite degrees of freedom."""
    v_new, v_old = s_new**2 / n_new, s_old**2 / n_old
    delta = new - old
    if v_new + v_old <= 0:
        return _independent(name, new, old, None, None, _exact_tol, "exact (no scatter)")
    se = math.sqrt(v_new + v_old)
    df = (v_new + v_old) ** 2 / (v_new**2 / (n_new - 1) + v_old**2 / (n_old - 1))
    t = delta / se
    return _independent(name, new, old, float(st.t.sf(t, df)), float(st.t.cdf(t, df)),
                        lambda a: float(st.t.isf(a, df)) * se, "Welch t")


def _f_test(name, s_new, n_new, s_old, n_old, kurtosis):
    """std (lower is better): F = s_new^2 / s_old^2 with kurtosis-adjusted degrees of freedom."""
    if s_new == 0 or s_old == 0:
        return _independent(name, s_new, s_old, None, None, _exact_tol, "exact (no scatter)")
    d_new = 1.0 / (2.0 * std_rel_se(kurtosis, n_new) ** 2)  # 2 (n - 1) / (kurtosis - 1)
    d_old = 1.0 / (2.0 * std_rel_se(kurtosis, n_old) ** 2)
    f = (s_new / s_old) ** 2
    return _independent(name, s_new, s_old, float(st.f.sf(f, d_new, d_old)),
                        float(st.f.cdf(f, d_new, d_old)),
                        lambda a: s_old * (math.sqrt(float(st.f.isf(a, d_new, d_old))) - 1.0),
                        "F (kurtosis-adjusted)")


def _fisher_test(new, old):
    """Converged fraction (higher is better): Fisher's exact test of the 2 x 2 table."""
    c_new, r_new, c_old, r_old = new["converged"], new["runs"], old["converged"], old["runs"]
    if min(r_new, r_old) == 0:
        return None
    p_new, p_old = c_new / r_new, c_old / r_old

    def p_less(c):
        return float(st.fisher_exact([[c, r_new - c], [c_old, r_old - c_old]],
                                     alternative="less").pvalue)

    def tol(a):  # the drop of the fraction at the most converged runs the test calls worse
        flagged = next((c for c in range(r_new, -1, -1) if c / r_new < p_old
                        and p_less(c) < a), None)
        return p_old - flagged / r_new if flagged is not None else p_old

    p_more = float(st.fisher_exact([[c_new, r_new - c_new], [c_old, r_old - c_old]],
                                   alternative="greater").pvalue)
    fig = _independent("converged fraction", p_new, p_old, p_less(c_new), p_more, tol,
                       "Fisher exact", lower_is_better=False)
    if p_new == p_old:
        fig["_direction"] = None
    return fig


def _pooled_kurtosis(sn, so):
    pairs = [(s.get("kurtosis"), s.get("n") or 0) for s in (sn, so)]
    pairs = [(k, n) for k, n in pairs if k is not None and n > 0]
    if not pairs:
        return None
    return sum(k * n for k, n in pairs) / sum(n for _, n in pairs)


def _independent_quantity(key, sn, so, n_new, n_old) -> tuple[list[dict], dict | None]:
    """The figures of one quantity of a case from the two summaries, and its sensitivity."""
    std_n, std_o = sn.get("std"), so.get("std")
    if std_n is None or std_o is None or min(n_new, n_old) < 2:
        return [], None  # fewer than two converged runs: no scatter to test against
    rn, ro = sn.get("error_bar_ratio"), so.get("error_bar_ratio")
    kurt = _pooled_kurtosis(sn, so)
    rows = [_welch_test(f"{key} |bias|", abs(sn["bias"]), abs(so["bias"]), std_n, n_new,
                        std_o, n_old),
            _f_test(f"{key} std", std_n, n_new, std_o, n_old, kurt)]

    def rmse_se(s, n):
        k = max(s.get("kurtosis") or 3.0, 3.0)
        var = ((k - 1.0) * s["std"] ** 4 + 4.0 * s["bias"] ** 2 * s["std"] ** 2) / n
        return math.sqrt(var) / (2.0 * s["rmse"]) if s["rmse"] else 0.0

    rows.append(_z_test(f"{key} rmse", sn["rmse"], so["rmse"],
                        math.hypot(rmse_se(sn, n_new), rmse_se(so, n_old))))
    if rn is not None and ro is not None:
        se = math.hypot(rn * std_rel_se(sn.get("kurtosis"), n_new),
                        ro * std_rel_se(so.get("kurtosis"), n_old))
        rows.append(_z_test(f"{key} |error-bar ratio - 1|", abs(rn - 1), abs(ro - 1), se))
    sens = None if std_o == 0 else {"quantity": key, "pairing": "independent", "n": n_new,
                                    "n_baseline": n_old, "correlation": 0.0, "kurtosis": kurt}
    return rows, sens


def _independent_case(new, old, quantities) -> tuple[list[dict], list[dict]]:
    rows, sens = [_fisher_test(new, old)], []
    for key in quantities:
        sn, so = new["stats"][key], old["stats"][key]
        r, s = _independent_quantity(key, sn, so, sn.get("n") or new["converged"],
                                     so.get("n") or old["converged"])
        rows += r
        sens += [s] if s else []
    return [r for r in rows if r is not None], sens


# --- the paired comparison (the same noise draws) -----------------------------------------


def pairing(result: dict, baseline: dict, new: dict, old: dict) -> tuple[list, list, str]:
    """Positions of the common runs in the result's and the baseline's ``per_run`` when both
    drew the same noise (same seed and record key; the run indices of one all in the other,
    so a result with more, or with ``allow_fewer_seeds`` fewer, seeds pairs on the common
    runs), else empty lists and why not."""
    if "per_run" not in old:
        return [], [], "the baseline has no per-run estimates"
    if "per_run" not in new:
        return [], [], "the result has no per-run estimates (give check the study folder)"
    if result.get("seed") is None or result.get("seed") != baseline.get("seed"):
        return [], [], f"other seed ({result.get('seed')} vs {baseline.get('seed')})"
    if new.get("record_key") != old.get("record_key"):
        return [], [], "other record key"
    at_new = {k: i for i, k in enumerate(new["per_run"]["run_index"])}
    at_old = {k: i for i, k in enumerate(old["per_run"]["run_index"])}
    common = sorted(set(at_new) & set(at_old))
    if not common or len(common) < min(len(at_new), len(at_old)):
        return [], [], "other run indices"
    return [at_new[k] for k in common], [at_old[k] for k in common], "same draws"


def _pairs(new, old, i_new, i_old, key):
    """Estimates and standard errors of ``key`` in the runs accepted in both, finite in both."""
    pn, po = new["per_run"], old["per_run"]
    en, eo = pn["estimate"].get(key), po["estimate"].get(key)
    if en is None or eo is None:
        return None
    sn = pn["std_error"].get(key) or [None] * len(en)
    so = po["std_error"].get(key) or [None] * len(eo)
    keep = [(a, b) for a, b in zip(i_new, i_old, strict=True)
            if pn["accepted"][a] and po["accepted"][b]
            and en[a] is not None and eo[b] is not None]
    x = np.array([eo[b] for _, b in keep], float)
    y = np.array([en[a] for a, _ in keep], float)
    se_pairs = [(so[b], sn[a]) for a, b in keep]
    have_se = all(s is not None and t is not None and s > 0 and t > 0 for s, t in se_pairs)
    se_x = np.array([s for s, _ in se_pairs], float) if have_se and keep else None
    se_y = np.array([t for _, t in se_pairs], float) if have_se and keep else None
    return x, y, se_x, se_y


def _scatter(x) -> float:
    """Sample std of ``x``, 0 for runs alike to rounding (the rule of
    :func:`bench.score.stats.case_stats`: std at most 1e-12 of the mean)."""
    std = float(np.std(x, ddof=1))
    return 0.0 if std <= 1e-12 * max(abs(float(np.mean(x))), 1e-300) else std


def _v_range(base, lo, hi):
    """Range of |base + d| - |base| for d in [lo, hi] (V-shaped in d)."""
    ends = [abs(base + lo) - abs(base), abs(base + hi) - abs(base)]
    low = -abs(base) if lo <= -base <= hi else min(ends)
    return low, max(ends)


def _paired_std(key, x, y, rho, kurt, margin, n):
    sx, sy = _scatter(x), _scatter(y)
    if sx == 0.0 or sy == 0.0:
        delta = sy - sx
        return _figure(f"{key} std", sy, sx, None,
                       "worse" if delta > 0 else "better" if delta < 0 else None,
                       abs(delta) > REL_FLOOR * sx, _exact_tol, "exact (no scatter)", "paired",
                       correlation=rho, n=n)
    lo, hi = paired.std_ratio_bounds(x, y, CONF)
    direction = "worse" if sy > sx else "better" if sy < sx else None
    practical = lo > margin if direction == "worse" else hi < 1.0 / margin

    def tol(a):
        return sx * (paired.detectable_std_ratio(n, n, rho, kurt, a, margin, CONF, 0.5) - 1)

    return _figure(f"{key} std", sy, sx, paired.pitman_morgan(x, y), direction, practical, tol,
                   "Pitman-Morgan (robust, HC4)", "paired", correlation=rho, n=n,
                   ratio=sy / sx, ratio_bounds=[lo, hi])


def _paired_bias(key, x, y, t_old, t_new, margin, n, rho):
    ex, ey = x - t_old, y - t_new
    b_old, b_new = float(np.mean(ex)), float(np.mean(ey))
    rmse_old = float(np.sqrt(np.mean(ex**2)))
    noisy = _scatter(x) > 0
    floor = (margin - 1.0) * rmse_old if noisy else REL_FLOOR * abs(b_old)
    m = paired.paired_mean(ex, ey, CONF)
    change = abs(b_new) - abs(b_old)
    direction = "worse" if change > 0 else "better" if change < 0 else None
    if m["p"] is None:
        practical, tol = abs(change) > floor, _exact_tol
    else:
        low, high = _v_range(b_old, m["lo"], m["hi"])
        practical = low > floor if direction == "worse" else high < -floor

        def tol(a):
            t_sig = float(st.t.isf(a / 2.0, n - 1))
            t_conf = float(st.t.isf((1.0 - CONF) / 2.0, n - 1))
            return max(t_sig * m["se"], floor + t_conf * m["se"])

    return _figure(f"{key} |bias|", abs(b_new), abs(b_old), m["p"], direction, practical, tol,
                   "paired t" if m["p"] is not None else "exact (no scatter)", "paired",
                   correlation=rho, n=n)


def _paired_error_bar(key, x, y, se_x, se_y, margin, n, rho):
    """The reported standard errors: the paired t-test of their run-by-run change (the std's
    change is the std figure's); worse when the error-bar ratio ``std / mean(se)`` moves away
    from 1, the change of the mean standard error beyond ``margin - 1`` of the baseline's."""
    m_old, m_new = float(np.mean(se_x)), float(np.mean(se_y))
    r_old, r_new = _scatter(x) / m_old, _scatter(y) / m_new
    change = abs(r_new - 1.0) - abs(r_old - 1.0)
    direction = "worse" if change > 0 else "better" if change < 0 else None
    floor = (margin - 1.0) * m_old
    t = paired.paired_mean(se_x, se_y, CONF)
    if t["p"] is None:
        practical, tol = abs(t["delta"]) > REL_FLOOR * m_old, _exact_tol
    else:
        practical = t["lo"] > floor or t["hi"] < -floor

        def tol(a):
            t_sig = float(st.t.isf(a / 2.0, n - 1))
            t_conf = float(st.t.isf((1.0 - CONF) / 2.0, n - 1))
            return max(t_sig * t["se"], floor + t_conf * t["se"])

    return _figure(f"{key} mean std error", m_new, m_old, t["p"], direction, practical, tol,
                   "paired t" if t["p"] is not None else "exact (no scatter)", "paired",
                   correlation=rho, n=n, error_bar_ratio=[r_old, r_new])


def _mcnemar(new, old, i_new, i_old):
    acc_new = [new["per_run"]["accepted"][a] for a in i_new]
    acc_old = [old["per_run"]["accepted"][b] for b in i_old]
    test = paired.mcnemar(acc_old, acc_new)
    n = len(acc_old)
    frac_new, frac_old = sum(acc_new) / n, sum(acc_old) / n
    direction = ("worse" if test["lost"] > test["gained"]
                 else "better" if test["lost"] < test["gained"] else None)

    def tol(a):  # the fewest runs lost (none gained) that the exact test flags, as a fraction
        return math.ceil(math.log2(2.0 / a)) / n

    def refused(case, at):  # refused runs per refusal category among the compared runs
        out: dict = {}
        for i in at:
            r = (case["per_run"].get("refusal") or [None] * (i + 1))[i]
            if r is not None:
                out[r] = out.get(r, 0) + 1
        return out

    return _figure("accepted fraction", frac_new, frac_old, test["p"], direction, True, tol,
                   "McNemar exact" if test["p"] is not None else "McNemar (no run changed)",
                   "paired", lost=test["lost"], gained=test["gained"],
                   refused=refused(new, i_new), refused_baseline=refused(old, i_old))


def _paired_case(new, old, i_new, i_old, quantities, margin):
    rows, sens = [_mcnemar(new, old, i_new, i_old)], []
    if rows[0]["p"] is None and rows[0]["_direction"] is None:
        rows[0]["test"] = "identical acceptance"
    for key in quantities:
        got = _pairs(new, old, i_new, i_old, key)
        if got is None:
            continue
        x, y, se_x, se_y = got
        n = len(x)
        if n < 3:
            continue  # too few runs accepted in both for a scatter
        same_se = se_x is None or np.array_equal(se_x, se_y)
        if np.array_equal(x, y) and same_se:
            rows.append(_figure(f"{key} (every figure)", None, None, None, None, False,
                                _exact_tol, "identical estimates", "paired", correlation=1.0,
                                n=n))
            if _scatter(x) > 0:  # what a change keeping the runs correlated would show
                sens.append({"quantity": key, "pairing": "paired", "n": n, "n_baseline": n,
                             "correlation": 1.0, "identical": True,
                             "kurtosis": _pooled_kurtosis({}, old["stats"][key])})
            continue
        sx, sy = _scatter(x), _scatter(y)
        rho = float(np.corrcoef(x, y)[0, 1]) if sx > 0 and sy > 0 else None
        so, sn = old["stats"][key], new["stats"][key]
        kurt = _pooled_kurtosis(sn, so)
        t_old = so["mean"] - so["bias"] if so.get("bias") is not None else 0.0
        t_new = sn["mean"] - sn["bias"] if sn.get("bias") is not None else t_old
        rows.append(_paired_bias(key, x, y, t_old, t_new, margin, n, rho))
        rows.append(_paired_std(key, x, y, rho, kurt, margin, n))
        if se_x is not None:
            rows.append(_paired_error_bar(key, x, y, se_x, se_y, margin, n, rho))
        if sx > 0:
            sens.append({"quantity": key, "pairing": "paired", "n": n, "n_baseline": n,
                         "correlation": rho if rho is not None else 0.0, "kurtosis": kurt})
    return [r for r in rows if r is not None], sens


# --- the family-wise decision -------------------------------------------------------------


def _decide(figures: list[dict], alpha: float) -> int:
    """Holm over every figure with seed noise; verdicts and tolerances. Returns m."""
    family = [f for f in figures if f.get("p") is not None]
    m = len(family)
    for f, adj in zip(family, paired.holm([f["p"] for f in family]), strict=True):
        f["p_adjusted"] = adj
    for f in figures:
        if "_direction" not in f:
            continue
        significant = f["p"] is None or f["p_adjusted"] <= alpha
        direction = f.pop("_direction")
        practical = f.pop("_practical")
        tol = f.pop("_tol")
        f["verdict"] = direction if significant and practical and direction else "same"
        f["alpha"] = alpha
        f["tolerance"] = tol(alpha / max(m, 1))
        f.setdefault("p_adjusted", None)
    return m


def assess(result: dict, baseline: dict, where: str = "baseline", alpha: float = ALPHA,
           allow_fewer_seeds: bool = False, quantities=None, margin: float = MARGIN) -> dict:
    """The gate's comparison of ``result`` with ``baseline``.

    Parameters
    ----------
    result, baseline : dict
        A result document (with ``per_run`` blocks for the paired comparison,
        :func:`load_result` of a study folder attaches them) and a baseline document.
    alpha : float
        Family-wise false-alarm probability of the whole gate, shared by Holm.
    quantities : list of str, optional
        The quantities to compare; default each baseline case's ``stats`` keys.
    margin : float
        The practical margin of the paired comparison (std ratio bound beyond it).

    Returns
    -------
    dict
        ``rows`` (one per compared figure: ``case, metric, baseline, result, tolerance, p,
        p_adjusted, alpha, verdict, test, pairing`` and, paired, ``correlation``),
        ``sensitivity`` (per case and quantity with scatter: the smallest std ratio flagged
        with 80 % power, ``detectable_std_ratio``), ``figures`` (m, the Holm family's size),
        ``pairing`` (per case: "same draws" or why the comparison is independent).
    """
    if not 0 < alpha < 1:
        raise GateError(f"--alpha: must lie in (0, 1), got {alpha}")
    if not margin >= 1:
        raise GateError(f"--margin: must be at least 1 (a std ratio), got {margin}")
    _check_comparable(result, baseline, where, allow_fewer_seeds)
    by_key = {_key(c["params"]): c for c in result["cases"]}
    rows, sens, how = [], [], {}
    for old in baseline["cases"]:
        label = ", ".join(f"{k}={v}" for k, v in old["params"].items()) or "base"
        new = by_key.get(_key(old["params"]))
        if new is None:
            rows.append({"case": label, "metric": "case", "baseline": None, "result": None,
                         "tolerance": None, "p": None, "alpha": None, "verdict": "missing"})
            continue
        qs = [q for q in (quantities or quantities_of(old)) if q in old["stats"]]
        gone = [q for q in qs if q not in new.get("stats", {})]
        rows += [{"case": label, "metric": q, "baseline": None, "result": None,
                  "tolerance": None, "p": None, "alpha": None, "verdict": "missing"}
                 for q in gone]
        qs = [q for q in qs if q not in gone]
        accepted_old = sum(old["per_run"]["accepted"]) if "per_run" in old else old["converged"]
        accepted_new = sum(new["per_run"]["accepted"]) if "per_run" in new else new["converged"]
        if accepted_old > 0 and accepted_new == 0:
            rows.append({"case": label, "metric": "converged", "baseline": accepted_old,
                         "result": 0, "tolerance": 0, "p": None, "alpha": None,
                         "verdict": "new failure"})
            continue
        i_new, i_old, why = pairing(result, baseline, new, old)
        how[label] = why
        case_rows, case_sens = (_paired_case(new, old, i_new, i_old, qs, margin) if i_old
                                else _independent_case(new, old, qs))
        rows += [{"case": label, **r} for r in case_rows]
        sens += [{"case": label, **s} for s in case_sens]
    m = _decide(rows, alpha)
    for s in sens:
        s["detectable_std_ratio"] = paired.detectable_std_ratio(
            s["n"], s["n_baseline"], s["correlation"], s["kurtosis"], alpha / max(m, 1), margin,
            CONF, POWER)
    return {"rows": rows, "sensitivity": sens, "figures": m, "alpha": alpha, "margin": margin,
            "pairing": how}


def compare(result: dict, baseline: dict, where: str = "baseline", alpha: float = ALPHA,
            allow_fewer_seeds: bool = False, quantities=None, margin: float = MARGIN
            ) -> list[dict]:
    """The rows of :func:`assess`: every compared figure with its verdict."""
    return assess(result, baseline, where, alpha, allow_fewer_seeds, quantities,
                  margin)["rows"]


def seeds_needed(assessment: dict, ratio: float) -> dict:
    """Per quantity, the seeds a baseline needs for the gate to flag a std ratio ``ratio``
    with 80 % power in every case (the measured correlations and the family's size kept);
    None where ``ratio`` is within the practical margin. Cases with identical runs measure no
    correlation and are left out (compare a candidate with the change to plan for it)."""
    m = max(assessment["figures"], 1)
    need: dict = {}
    for s in assessment["sensitivity"]:
        if s.get("identical"):  # no change to measure a correlation on
            continue
        n = paired.seeds_for(ratio, s["correlation"], s["kurtosis"], assessment["alpha"] / m,
                             assessment["margin"], CONF, POWER)
        q = s["quantity"]
        if q not in need or need[q] is not None and (n is None or n > need[q]):
            need[q] = n
    return need


def format_sensitivity(assessment: dict) -> str:
    """Per quantity: the smallest std ratio flagged with 80 % power, over the cases with
    scatter (the least sensitive case named), and how the cases were compared."""
    by_q: dict = {}
    for s in assessment["sensitivity"]:
        by_q.setdefault(s["quantity"], []).append(s)
    how = assessment["pairing"].values()
    n_paired = sum(h == "same draws" for h in how)
    reasons = sorted({h for h in how if h != "same draws"})
    lines = [f"comparison: paired on the same noise draws in {n_paired} of {len(how)} cases"
             + (f"; independent in the others ({'; '.join(reasons)})" if reasons else ""),
             f"false alarms: {assessment['alpha']:g} for the whole gate, Holm over "
             f"{assessment['figures']} figures; practical margin: std ratio "
             f"{assessment['margin']:g} at {CONF:.0%}",
             f"smallest std change flagged with {POWER:.0%} power (per quantity, its least "
             "sensitive case):"]
    for q, ss in by_q.items():
        worst = max(ss, key=lambda s: s["detectable_std_ratio"])
        best = min(s["detectable_std_ratio"] for s in ss)
        rho = [s["correlation"] for s in ss if s["pairing"] == "paired" and not s.get("identical")]
        corr = (f", correlation {min(rho):.3g}-{max(rho):.3g}" if rho
                else ", identical runs: a change that keeps them correlated"
                if any(s.get("identical") for s in ss) else "")
        lines.append(f"  {q:22s} std x{worst['detectable_std_ratio']:.3f} "
                     f"(best case x{best:.3f}; {worst['pairing']}, {worst['n']} runs{corr}; "
                     f"least sensitive: {worst['case']})")
    if not by_q:
        lines.append("  (no case with seed noise: every figure is compared exactly, any change "
                     f"beyond {REL_FLOOR:.0%} is flagged)")
    return "\n".join(lines)


def _refusals(row) -> str:
    """The accepted-fraction row's discordant runs and refusal categories, in words."""
    if "lost" not in row:
        return ""
    cats = ", ".join(f"{k} {v}" for k, v in sorted(row.get("refused", {}).items()))
    return (f"; {row['lost']} runs newly refused, {row['gained']} newly accepted"
            + (f"; refused now: {cats}" if cats else ""))


def format_table(rows, only_changes=True) -> str:
    """A readable table of the gate's rows (by default only those not 'same')."""
    shown = [r for r in rows if not only_changes or r["verdict"] != "same"]
    if not shown:
        return "regression gate: every compared figure is within tolerance"

    def f(x):
        return "" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)

    lines = [f"{'verdict':12s} {'case':40s} {'metric':28s} {'baseline':>10s} {'result':>10s} "
             f"{'tolerance':>10s} {'p':>9s} {'p Holm':>9s} {'corr':>6s} test"]
    for r in shown:
        lines.append(f"{r['verdict']:12s} {r['case'][:40]:40s} {r['metric'][:28]:28s} "
                     f"{f(r['baseline']):>10s} {f(r['result']):>10s} {f(r['tolerance']):>10s} "
                     f"{f(r.get('p')):>9s} {f(r.get('p_adjusted')):>9s} "
                     f"{f(r.get('correlation')):>6s} {r.get('test', '')}"
                     f"{' (' + r['pairing'] + ')' if r.get('pairing') else ''}"
                     f"{_refusals(r)}")
    return "\n".join(lines)


def format_seeds_needed(need: dict, ratio: float, assessment: dict) -> str:
    """The ``--seeds-for`` answer in words."""
    lines = [f"seeds for the gate to flag a std ratio x{ratio:g} with {POWER:.0%} power in every "
             "case (the measured correlations kept):"]
    for q, n in need.items():
        lines.append(f"  {q:22s} " + (f"{n} seeds" if n is not None else
                                        f"not reachable (within the practical margin "
                                        f"{assessment['margin']:g}, or beyond 100000 seeds)"))
    if not need:
        lines.append("  (no case with seed noise and a measured correlation: compare a "
                     "candidate that differs from the baseline)")
    return "\n".join(lines)
