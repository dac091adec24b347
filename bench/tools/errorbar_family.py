"""Error-bar honesty of a study's cases from their runs (issue 22), for the engineer's own
measurements: ``python -m bench.tools.errorbar_family SCENARIO [--seeds N] [--workers W]
[--only TEXT ...] [--json FILE]``.

Per case and quantity (zeta, omega, tau, 1/T_theta2), over the runs kept:

- ``ratio_robust``: ``1.4826 MAD(estimates) / median(standard errors)`` (a robust scatter over a
  robust error bar: one runaway fit does not make the figure);
- ``coverage``: the fraction of runs whose ``estimate +- 1.96 se`` holds the Monte Carlo mean
  (the bars' honesty apart from the LOES's bias against the truth);
- ``ratio_mean``: ``std(estimates) / mean(standard errors)`` (the stats table's ratio), beside;
- ``excluded``: tau within 2 standard errors of 0 (a bound), 1/T_theta2 where b1's relative
  standard error exceeds 15 % (the ratio b0/b1 is then not near normal) -- the exclusions of
  issue 22's done-when.

The runs kept are those the bench's acceptance rule accepts (``bench.score.acceptance``: a
run's ``converged``), as in every study statistic.

The runs are the study's own (``bench.study.harness.run_one``: same seeds, same records).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from bench import forms, scenario
from bench.study import harness
from bench.study.prepare import prepare

__all__ = ["QUANTITIES", "case_figures", "main", "robust_figures"]

QUANTITIES = forms.get("q").scored_names  # the q form's (bench.forms)
_MAD_TO_STD = 1.4826          # 1 / Phi^-1(3/4): MAD of a normal sample to its std
_Z95 = 1.959964


def robust_figures(values, std_errors) -> dict:
    """The figures of the module docstring for one quantity's estimates and standard errors."""
    x, se = np.asarray(values, dtype=float), np.asarray(std_errors, dtype=float)
    ok = np.isfinite(x) & np.isfinite(se) & (se > 0)
    x, se = x[ok], se[ok]
    if len(x) < 5:
        return {"runs": int(len(x))}
    med_se = float(np.median(se))
    mad = float(np.median(np.abs(x - np.median(x))))
    mean = float(np.mean(x))
    return {"runs": int(len(x)), "ratio_robust": _MAD_TO_STD * mad / med_se,
            "coverage": float(np.mean(np.abs(x - mean) <= _Z95 * se)),
            "ratio_mean": float(np.std(x, ddof=1) / np.mean(se)),
            "median": float(np.median(x)), "median_se": med_se}


def _std_errors(row, key):
    return row["std_error"] if key is None else row["extra"].get(key, {})


def case_figures(rows, band_rad_s, tau_max_s, std_key=None) -> dict:
    """Every quantity's figures over the kept runs of one case, with its exclusions; the
    standard errors are the reported ones, or ``extra[std_key]`` (e.g. ``std_error_white``)."""
    good = [r for r in rows if r["converged"]]  # accepted by the bench's rule
    rows_se = [_std_errors(r, std_key) for r in good]
    out = {"runs": len(rows), "kept": len(good)}
    for q in QUANTITIES:
        fig = robust_figures([r["estimate"][q] for r in good],
                             [se.get(q, np.nan) for se in rows_se])
        if q == "tau_s" and "median" in fig and fig["median"] < 2.0 * fig["median_se"]:
            fig["excluded"] = "tau within 2 standard errors of 0"
        if q == "inv_t_theta2_rad_s" and good:
            rel = np.median([abs(r["std_error"]["b1"] / r["estimate"]["b1"]) for r in good])
            # (b1's own reported standard error decides the exclusion, whatever std_key)
            if rel > 0.15:
                fig["excluded"] = f"b1's relative standard error {rel:.2f} > 0.15"
        out[q] = fig
    return out


def _one_case(args):
    path, index, seeds, std_keys = args
    sc = scenario.load(path)
    case = sc.cases[index]
    prep = prepare(case, sc.base_dir)
    t0 = time.perf_counter()
    rows = [harness.run_one(prep, sc.seed, k).to_row() for k in range(seeds)]
    ident_ms = 1e3 * float(np.median([r["seconds"] for r in rows]))
    band = tuple(case.identify.get("band_rad_s", (0.1, 10.0)))
    tau_max = float(case.identify.get("tau_max_s", 0.3))
    fig = case_figures(rows, band, tau_max)
    fig.update(params=case.params, identify_ms_median=ident_ms,
               wall_s=time.perf_counter() - t0)
    for key in std_keys:
        fig[key] = case_figures(rows, band, tau_max, key)
    return index, fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.tools.errorbar_family",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only", action="append", default=[],
                    help="keep the cases whose parameter values contain every TEXT given")
    ap.add_argument("--std-key", action="append", default=[],
                    help="also the figures of the standard errors in extra[KEY] "
                         "(std_error_white, std_error_cluster)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    sc = scenario.load(args.scenario)
    seeds = args.seeds or sc.seeds
    pick = [c.index for c in sc.cases
            if all(any(t in str(v) for v in c.params.values()) for t in args.only)]
    jobs = [(args.scenario, i, seeds, tuple(args.std_key)) for i in pick]
    results = {}
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            for index, fig in pool.map(_one_case, jobs):
                results[index] = fig
                _print(fig)
    else:
        for job in jobs:
            index, fig = _one_case(job)
            results[index] = fig
            _print(fig)
    if args.json:
        args.json.write_text(json.dumps({"scenario": sc.name, "seed": sc.seed, "seeds": seeds,
                                         "cases": [results[i] for i in pick]}, indent=1))
    return 0


def _print(fig, prefix=""):
    cells = []
    for q in QUANTITIES:
        f = fig.get(q, {})
        if "ratio_robust" in f:
            flag = "x" if "excluded" in f else ""
            cells.append(f"{q[:5]} {f['ratio_robust']:.2f}/{f['coverage']:.2f}/"
                         f"{f['ratio_mean']:.2f}{flag}")
    label = prefix + " ".join(str(v) for v in fig["params"].values())
    print(f"{label}: kept {fig['kept']}/{fig['runs']} {fig['identify_ms_median']:.1f} ms | "
          + " | ".join(cells), flush=True)
    for key, sub in fig.items():
        if key.startswith("std_error_"):
            _print({**sub, "params": fig["params"],
                    "identify_ms_median": fig["identify_ms_median"]}, f"  [{key}] ")


if __name__ == "__main__":
    sys.exit(main())
