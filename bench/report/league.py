"""The league table of a study with more than one method, computed from its store alone.

Cases are grouped by every parameter but ``identify.method``; in each group every method gets,
per headline quantity of the case's form (:attr:`bench.forms.Form.headline_names`: the q form's
zeta, omega, tau): bias against the truth, std, RMSE, error-bar ratio (Monte Carlo std / mean
reported standard error) and the coverage of its 95 % intervals (``coverage_95`` of
:mod:`bench.score.stats`: the fraction of converged runs whose estimate +/- 1.96 SE covers the
Monte Carlo mean, so the error bars are judged apart from the definitional bias against the
MIL-STD truth);
beside them the converged fraction, the median J ratio to the truth and the ms per
identification. Two methods' difference counts as larger than its Monte Carlo uncertainty when

- their std ratio lies outside its 95 % interval around 1, from each std's relative standard
  error (:func:`bench.score.stats.std_rel_se`, kurtosis-aware), or
- the 95 % interval of their RMSE difference, from a seeded paired bootstrap over the runs both
  converged on, excludes 0. Run k of two methods on the same record shares its noise draw
  (common random numbers, ``bench.noise.run_rng``), so the runs are resampled in pairs.
"""

from __future__ import annotations

import math

import numpy as np

from bench import forms
from bench.report.blocks import Heading, Image, Paragraph, Table, code, spans, strong
from bench.report.labels import QUANTITIES, case_words, natural_key
from bench.report.plotting import pyplot, save_figure
from bench.score.stats import COVERAGE_Z, std_rel_se
from bench.study.results import result_document

__all__ = ["league", "league_blocks", "headline", "ranking", "ranking_blocks",
           "few_seeds_caveat", "write_league_plot", "LEAGUE_PLOT", "COVER_Z", "BOOTSTRAP_DRAWS",
           "BOOTSTRAP_SEED", "ERROR_BAR_RANGE", "FEW_SEEDS"]

METHOD_KEY = "identify.method"
NOISE_KEY = "noise.level"
COVER_Z = COVERAGE_Z  # two-sided 95 % normal quantile
BOOTSTRAP_DRAWS = 2000
BOOTSTRAP_SEED = 20160301
LEAGUE_PLOT = "league"
# an error bar is honest when the Monte Carlo std is within this factor range of the mean
# reported standard error (issue 3's target; the error-bar ratio r = std / mean SE)
ERROR_BAR_RANGE = (0.8, 1.25)
# below this many seeds a Monte Carlo std, error-bar ratio or coverage is itself rough (a std
# from n runs has a relative standard error of about 1 / sqrt(2 (n - 1)): 13 % at 30)
FEW_SEEDS = 30


def _group_key(params: dict) -> tuple:
    return tuple((k, repr(v)) for k, v in params.items() if k != METHOD_KEY)


def _reading_order(group: dict) -> tuple:
    """Plant and input first, then the noise level (numerically)."""
    params = group["params"]
    return (tuple(natural_key(k, v) for k, v in params.items() if k != NOISE_KEY),
            float(params.get(NOISE_KEY, 0.0)))


def _keys(case: dict) -> tuple[str, ...]:
    """The quantities the league compares: the case's form's headline ones."""
    return forms.of(case["truth"]).headline_names


def _method_row(case: dict) -> dict:
    quantities = {}
    for key in _keys(case):
        st = case["stats"][key]
        quantities[key] = {f: st.get(f) for f in ("bias", "std", "rmse", "error_bar_ratio", "n",
                                                  "kurtosis")}
        quantities[key]["coverage"] = st.get("coverage_95")
    secs = case.get("seconds_per_run")
    return {"method": case["params"].get(METHOD_KEY), "case": case_words(case["params"]),
            "runs": case["runs"], "converged": case["converged"],
            "converged_fraction": case["converged"] / case["runs"] if case["runs"] else None,
            "ms_per_identification": None if secs is None else 1e3 * secs,
            "j_ratio_median": case.get("fit_cost_ratio_median"), "quantities": quantities}


def _estimates(runs: list[dict], key: str) -> dict[int, float]:
    out = {}
    for r in runs:
        x = r["estimate"].get(key) if r["converged"] else None
        if x is not None and math.isfinite(x):
            out[r["run_index"]] = float(x)
    return out


def _std_ratio(qa: dict, qb: dict) -> dict:
    """std_b / std_a with the 95 % interval of its logarithm from both stds' relative SEs."""
    sa, sb = qa.get("std"), qb.get("std")
    if not sa or not sb or (qa.get("n") or 0) < 2 or (qb.get("n") or 0) < 2:
        return {"std_ratio": None, "std_ratio_ci": None, "std_differs": False}
    rel = math.hypot(std_rel_se(qa.get("kurtosis"), qa["n"]), std_rel_se(qb.get("kurtosis"),
                                                                         qb["n"]))
    ratio = sb / sa
    lo, hi = ratio * math.exp(-COVER_Z * rel), ratio * math.exp(COVER_Z * rel)
    return {"std_ratio": ratio, "std_ratio_ci": [lo, hi], "std_differs": not lo <= 1.0 <= hi}


def _rmse_difference(xa: dict, xb: dict, truth: float, rng) -> dict:
    """RMSE_b - RMSE_a over the common runs with its paired-bootstrap 95 % interval."""
    common = sorted(set(xa) & set(xb))
    if len(common) < 2:
        return {"common_runs": len(common), "rmse_diff": None, "rmse_diff_ci": None,
                "rmse_differs": False}
    ea = (np.array([xa[k] for k in common]) - truth) ** 2
    eb = (np.array([xb[k] for k in common]) - truth) ** 2
    diff = float(np.sqrt(eb.mean()) - np.sqrt(ea.mean()))
    idx = rng.integers(0, len(common), size=(BOOTSTRAP_DRAWS, len(common)))
    boot = np.sqrt(eb[idx].mean(axis=1)) - np.sqrt(ea[idx].mean(axis=1))
    lo, hi = (float(v) for v in np.percentile(boot, [2.5, 97.5]))
    return {"common_runs": len(common), "rmse_diff": diff, "rmse_diff_ci": [lo, hi],
            "rmse_differs": not lo <= 0.0 <= hi}


def league(store, doc: dict | None = None) -> dict:
    """The league table of the study in ``store`` (a :class:`bench.study.store.Store`).

    Parameters
    ----------
    store : bench.study.store.Store
        The study's open store.
    doc : dict, optional
        ``bench.study.results.result_document(store)``, computed when not given.

    Returns
    -------
    dict
        ``{"schema_version", "scenario", "bootstrap": {draws, seed}, "groups": [...]}``; each
        group has ``params`` (all but the method), ``case`` (in words), ``methods`` (one row per
        method) and ``differences`` (per pair of methods and quantity). Groups with a single
        method are left out.
    """
    doc = doc or result_document(store)
    seeds = doc.get("seeds")
    groups: dict[tuple, dict] = {}
    for case, stored in zip(doc["cases"], store.cases(), strict=True):
        if METHOD_KEY not in case["params"]:
            continue
        runs = [r for r in store.runs(stored["case_index"])
                if seeds is None or r["run_index"] < seeds]
        params = {k: v for k, v in case["params"].items() if k != METHOD_KEY}
        g = groups.setdefault(_group_key(case["params"]),
                              {"params": params, "case": case_words(params), "cases": []})
        g["cases"].append((case, runs))
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    out = []
    for g in sorted(groups.values(), key=_reading_order):
        if len(g["cases"]) < 2:
            continue
        rows = [_method_row(c) for c, _ in g["cases"]]
        keys = _keys(g["cases"][0][0])
        diffs = []
        for i, (ca, ra) in enumerate(g["cases"]):
            for j in range(i + 1, len(rows)):
                cb, rb = g["cases"][j]
                for key in keys:
                    diffs.append({"a": rows[i]["method"], "b": rows[j]["method"],
                                  "quantity": key,
                                  **_std_ratio(rows[i]["quantities"][key],
                                               rows[j]["quantities"][key]),
                                  **_rmse_difference(_estimates(ra, key), _estimates(rb, key),
                                                     ca["truth"][key], rng)})
        out.append({"params": g["params"], "case": g["case"], "methods": rows,
                    "differences": diffs, "quantities": list(keys)})
    return {"schema_version": 1, "scenario": doc.get("scenario"), "seeds": seeds,
            "bootstrap": {"draws": BOOTSTRAP_DRAWS, "seed": BOOTSTRAP_SEED}, "groups": out}


def _num(x, spec):
    return "n/a" if x is None else format(x, spec)


def _scaled(x, key):
    q = QUANTITIES[key]
    return "n/a" if x is None else f"{x * q.scale:.{q.digits}f}"


def _pct(x):
    return "n/a" if x is None else f"{x:.0%}"


def _difference_cells(diffs: list[dict]) -> list[str]:
    """Per quantity ``"std ratio / RMSE difference"``, each marked ``*`` beyond its Monte Carlo
    uncertainty."""
    cells = []
    for d in diffs:
        q = QUANTITIES[d["quantity"]]
        ratio = "n/a" if d["std_ratio"] is None else f"{d['std_ratio']:.3g}x"
        rmse = ("n/a" if d["rmse_diff"] is None
                else f"{d['rmse_diff'] * q.scale:+.{q.digits + 1}f}")
        cells.append(f"{ratio}{' *' if d['std_differs'] else ''} / "
                     f"{rmse}{' *' if d['rmse_differs'] else ''}")
    return cells


def league_blocks(table: dict) -> list:
    """The comparison section (:mod:`bench.report.blocks`) of a :func:`league` document; empty
    when no group has more than one method. Groups of different forms get a table each."""
    if not table["groups"]:
        return []
    by_keys: dict[tuple, list] = {}
    for g in table["groups"]:
        by_keys.setdefault(tuple(_group_keys(g)), []).append(g)
    boot = table["bootstrap"]
    out = [Heading(2, "Method comparison"),
           Paragraph(spans(
               "Per case and method: bias against the MIL-STD-1797A truth, Monte Carlo std and "
               "RMSE; conv. = converged fraction; ms/id = ms per identification; J / truth J = "
               "median over runs of the identified LOES's MIL-STD-1797A mismatch over the "
               "truth's; r = error-bar ratio (std / mean reported SE, 1 = honest); cov. = "
               "fraction of runs whose estimate ± 1.96 SE covers the Monte Carlo mean (95 % "
               "for honest error bars, apart from the bias). Computed by ",
               code("bench/report/league.py"), ".",
               *((" " + few_seeds_caveat(table.get("seeds")),)
                 if few_seeds_caveat(table.get("seeds")) else ())))]
    diff_tables = []
    for keys, groups in by_keys.items():
        tables, diff_rows = _league_rows(keys, groups)
        out.append(tables)
        if diff_rows:
            diff_tables.append(Table(["case", "b vs a",
                                      *(f"{QUANTITIES[k].label} std ratio / RMSE diff"
                                        for k in keys)], diff_rows))
    return [*out,
            Heading(3, "Differences larger than their Monte Carlo uncertainty"),
            Paragraph(f"Per pair of methods \"b vs a\" and quantity: std_b / std_a and RMSE_b - "
                      f"RMSE_a (RMSE over the runs both converged on), marked * when larger than "
                      f"their Monte Carlo uncertainty: a std ratio when 1 lies outside its 95 % "
                      f"interval (each std's kurtosis-aware relative standard error), an RMSE "
                      f"difference when 0 lies outside the 95 % interval of a paired bootstrap "
                      f"over the common runs ({boot['draws']} draws, seed {boot['seed']}; run k "
                      "of every method sees the same noise). Noise-free cases have no Monte Carlo "
                      "uncertainty: every RMSE difference there is marked. Pairs with no marked "
                      "difference are left out; the intervals are in "
                      "the JSON of `loes-bench compare --json`."),
            *(diff_tables or [Paragraph("No difference between methods is larger than its "
                                        "Monte Carlo uncertainty.")]),
            Image(f"{LEAGUE_PLOT}.png", "std (solid) and RMSE (dashed) against noise level per "
                  "method, one row per plant and input")]


def _group_keys(g: dict) -> list[str]:
    """A league group's quantities (a document written before groups named them: the q form's)."""
    return g.get("quantities") or list(forms.get(forms.DEFAULT_FORM).headline_names)


def _league_rows(keys, groups) -> tuple[Table, list]:
    head = ["case", "method", "conv.", "ms/id", "J / truth J",
            *(f"{QUANTITIES[k].label} bias / std / RMSE" for k in keys),
            *(f"{QUANTITIES[k].short} r / cov." for k in keys)]
    rows, diff_rows = [], []
    for g in groups:
        for m in g["methods"]:
            qs = m["quantities"]
            rows.append([g["case"], m["method"], _pct(m["converged_fraction"]),
                         _num(m["ms_per_identification"], ".2f"), _num(m["j_ratio_median"], ".2f"),
                         *(f"{_scaled(qs[k]['bias'], k)} / {_scaled(qs[k]['std'], k)} / "
                           f"{_scaled(qs[k]['rmse'], k)}" for k in keys),
                         *(f"{_num(qs[k]['error_bar_ratio'], '.2f')} / "
                           f"{_pct(qs[k]['coverage'])}" for k in keys)])
        pairs: dict[tuple, list] = {}
        for d in g["differences"]:
            pairs.setdefault((d["b"], d["a"]), []).append(d)
        for (b, a), diffs in pairs.items():
            if any(d["std_differs"] or d["rmse_differs"] for d in diffs):
                diff_rows.append([g["case"], f"{b} vs {a}", *_difference_cells(diffs)])
    return Table(head, rows), diff_rows


def _top_groups(table: dict) -> list[dict]:
    """One group per plant and input (every parameter but the noise level): its highest noise
    level's, in the league's reading order."""
    top: dict[tuple, dict] = {}
    for g in table["groups"]:
        rest = tuple((k, repr(v)) for k, v in g["params"].items() if k != NOISE_KEY)
        level = float(g["params"].get(NOISE_KEY, 0.0))
        if rest not in top or level > float(top[rest]["params"].get(NOISE_KEY, 0.0)):
            top[rest] = g
    return list(top.values())


def _honest(m: dict, key: str) -> bool:
    r = m["quantities"][key]["error_bar_ratio"]
    return r is not None and ERROR_BAR_RANGE[0] <= r <= ERROR_BAR_RANGE[1]


def ranking(table: dict) -> list[dict]:
    """The league's answer, per plant and input at its highest noise level and per quantity:
    the method with the least RMSE against the MIL-STD truth, the runner-up, whether the lead
    exceeds its Monte Carlo uncertainty (0 outside the paired-bootstrap 95 % interval of the
    RMSE difference, :func:`league`) and which methods' error bars are honest
    (:data:`ERROR_BAR_RANGE`)."""
    rows = []
    for g in _top_groups(table):
        rest = {k: v for k, v in g["params"].items() if k != NOISE_KEY}
        for key in _group_keys(g):
            ranked = sorted((m for m in g["methods"] if m["quantities"][key]["rmse"] is not None),
                            key=lambda m: m["quantities"][key]["rmse"])
            if len(ranked) < 2:
                continue
            best, second = ranked[0], ranked[1]
            d = next(d for d in g["differences"] if d["quantity"] == key
                     and {d["a"], d["b"]} == {best["method"], second["method"]})
            ci = d["rmse_diff_ci"]
            if ci is not None and d["b"] == best["method"]:  # the runner-up's minus the best's
                ci = [-ci[1], -ci[0]]
            rows.append({"case": case_words(rest) or "all cases",
                         "noise_level": float(g["params"].get(NOISE_KEY, 0.0)),
                         "quantity": key, "best": best["method"],
                         "best_rmse": best["quantities"][key]["rmse"],
                         "runner_up": second["method"],
                         "runner_up_rmse": second["quantities"][key]["rmse"],
                         "lead_exceeds_uncertainty": bool(d["rmse_differs"]),
                         "lead_ci": ci,
                         "honest_error_bars": [m["method"] for m in ranked if _honest(m, key)]})
    return rows


def few_seeds_caveat(seeds) -> str:
    """A sentence for every figure from fewer than :data:`FEW_SEEDS` seeds, else ""."""
    if seeds is None or seeds >= FEW_SEEDS:
        return ""
    return (f"Caveat: {seeds} seeds per case, fewer than {FEW_SEEDS}: each std, error-bar ratio "
            f"and coverage here is rough (a std from {seeds} runs has a relative standard error "
            f"of about {1 / math.sqrt(2 * max(seeds - 1, 1)):.0%}).")


def ranking_blocks(table: dict) -> list:
    """The ranking (:func:`ranking`) as report blocks: a heading, how to read it, one table
    row per plant, input and quantity; empty without a league."""
    rows = ranking(table)
    if not rows:
        return []
    cells = []
    for r in rows:
        q = QUANTITIES[r["quantity"]]
        ci = r["lead_ci"]
        interval = ("" if ci is None else
                    f" (95 % interval {ci[0] * q.scale:+.{q.digits + 1}f} to "
                    f"{ci[1] * q.scale:+.{q.digits + 1}f})")
        cells.append((r["case"], f"{r['noise_level'] * 100:g} %", q.label,
                      f"{r['best']} {_scaled(r['best_rmse'], r['quantity'])}",
                      f"{r['runner_up']} {_scaled(r['runner_up_rmse'], r['quantity'])}",
                      ("yes" if r["lead_exceeds_uncertainty"] else "no") + interval,
                      ", ".join(r["honest_error_bars"]) or "none"))
    boot = table["bootstrap"]
    caveat = few_seeds_caveat(table.get("seeds"))
    return [Heading(2, "Ranking"),
            Paragraph(f"Per plant and input at its highest noise level and per quantity: the "
                      f"method with the least RMSE against the MIL-STD-1797A truth, the "
                      f"runner-up, whether the lead exceeds its Monte Carlo uncertainty (yes when "
                      f"0 lies outside the paired-bootstrap 95 % interval of the runner-up's "
                      f"RMSE minus the leader's, {boot['draws']} draws, seed {boot['seed']}), "
                      f"and the methods whose error bars are honest (error-bar ratio within "
                      f"{ERROR_BAR_RANGE[0]}-{ERROR_BAR_RANGE[1]}), least RMSE first."
                      + (f" {caveat}" if caveat else "")),
            Table(("plant, input", "noise", "quantity", "least RMSE", "runner-up",
                   "lead beyond the Monte Carlo uncertainty", "honest error bars"), cells)]


def headline(table: dict) -> list[tuple]:
    """The league's verdict in running text, one item per plant and input at its highest noise
    level: per quantity the methods by RMSE, least first, and whether the leader's difference
    from the runner-up exceeds its paired-bootstrap 95 % interval ("<") or not ("≈")."""
    items = []
    for g in _top_groups(table):
        rest = {k: v for k, v in g["params"].items() if k != NOISE_KEY}
        level = float(g["params"].get(NOISE_KEY, 0.0))
        parts = []
        for key in _group_keys(g):
            q = QUANTITIES[key]
            ranked = sorted((m for m in g["methods"] if m["quantities"][key]["rmse"] is not None),
                            key=lambda m: m["quantities"][key]["rmse"])
            if len(ranked) < 2:
                continue
            best, second = ranked[0]["method"], ranked[1]["method"]
            d = next(d for d in g["differences"] if d["quantity"] == key
                     and {d["a"], d["b"]} == {best, second})
            rmse = [f"{m['method']} {_scaled(m['quantities'][key]['rmse'], key)}"
                    for m in ranked]
            sign, sure = ("<", "beyond") if d["rmse_differs"] else ("≈", "within")
            parts.append(f"{q.label}: {rmse[0]} {sign} {rmse[1]} "
                         f"({sure} the Monte Carlo uncertainty)"
                         + "".join(f", {r}" for r in rmse[2:]))
        if parts:
            items.append(spans(strong(f"{case_words(rest) or 'all cases'}, "
                                      f"{level * 100:g} % noise, least RMSE against the "
                                      "MIL-STD truth"),
                               ": " + "; ".join(parts) + "."))
    return items


def write_league_plot(table: dict, out_dir) -> list:
    """Std (solid) and RMSE (dashed) against noise level per method, one row of panels per
    setting of the other parameters (plant, input), one column per quantity; PNG + SVG."""
    rows: dict[tuple, dict] = {}
    for g in table["groups"]:
        rest = {k: v for k, v in g["params"].items() if k != NOISE_KEY}
        r = rows.setdefault(tuple((k, repr(v)) for k, v in rest.items()),
                            {"title": case_words(rest) or "all cases", "points": {},
                             "keys": _group_keys(g)})
        level = float(g["params"].get(NOISE_KEY, 0.0))
        for m in g["methods"]:
            r["points"].setdefault(m["method"], []).append((level, m["quantities"]))
    if not rows:
        return []
    plt = pyplot()
    width = max(len(r["keys"]) for r in rows.values())
    fig, axes = plt.subplots(len(rows), width, squeeze=False,
                             figsize=(4.2 * width, 2.8 * len(rows) + 0.6))
    methods = list(dict.fromkeys(m for r in rows.values() for m in r["points"]))
    for i, r in enumerate(rows.values()):
        for j in range(len(r["keys"]), width):
            axes[i, j].set_visible(False)
        for j, key in enumerate(r["keys"]):
            ax, q = axes[i, j], QUANTITIES[key]
            for m, pts in r["points"].items():
                pts = sorted(pts, key=lambda p: p[0])
                lev = [100 * p[0] for p in pts]
                color = f"C{methods.index(m)}"
                for field, style in (("std", "-"), ("rmse", "--")):
                    y = [p[1][key][field] for p in pts]
                    y = [np.nan if v is None else v * q.scale for v in y]
                    ax.plot(lev, y, style, color=color, marker="o", ms=3,
                            label=f"{m} {field}" if field == "std" or i + j == 0 else None)
            ax.set_yscale("symlog", linthresh=1e-3 * q.scale)
            ax.set_title(f"{r['title']}: {q.short}", fontsize=9)
            ax.set_xlabel("noise (%)")
            ax.set_ylabel(q.label)
            ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8)
    caveat = few_seeds_caveat(table.get("seeds"))
    fig.suptitle("Std (solid) and RMSE against the truth (dashed) per method"
                 + (f"\n{table['seeds']} seeds per case (< {FEW_SEEDS}): rough" if caveat else ""))
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    return save_figure(fig, out_dir, LEAGUE_PLOT)
