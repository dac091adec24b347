"""Every study report's per-run table and its acceptance section, from the store alone.

``runs.csv`` (next to ``results.json``) has one row per run the report counts
(``bench.study.results.study_runs``): ``case_index``, ``label``, ``run_index``, ``method``,
``accepted``, ``refusal``, ``refusal_detail``, then every estimate as ``est_NAME`` and every
standard error as ``se_NAME`` (the names of the run's form, as ``export``'s CSV). A reader can
recompute each case's statistics from the accepted rows and see every refused one with its
reason (``bench.score.acceptance``).
"""

from __future__ import annotations

import csv
from pathlib import Path

from bench.report.blocks import Heading, Paragraph, Table, code, spans
from bench.report.labels import case_name
from bench.score import acceptance
from bench.study.results import study_runs
from bench.study.store import Store

__all__ = ["RUNS_CSV", "run_rows", "write_runs_csv", "acceptance_blocks"]

RUNS_CSV = "runs.csv"
_HEAD = ("case_index", "label", "run_index", "method", "accepted", "refusal", "refusal_detail")


def run_rows(store: Store) -> list[dict]:
    """The rows of ``runs.csv`` (module docstring)."""
    labels = {c["case_index"]: c["label"] for c in store.cases()}
    rows = []
    for r in study_runs(store):
        row = {"case_index": r["case_index"], "label": labels.get(r["case_index"]),
               "run_index": r["run_index"], "method": r["method"], "accepted": r["accepted"],
               "refusal": r["refusal"], "refusal_detail": r["refusal_detail"]}
        row.update({f"est_{k}": v for k, v in r["estimate"].items()})
        row.update({f"se_{k}": v for k, v in r["std_error"].items()})
        rows.append(row)
    return rows


def write_runs_csv(store: Store, out_dir) -> Path:
    """Write ``out_dir / runs.csv``; returns its path."""
    rows = run_rows(store)
    path = Path(out_dir) / RUNS_CSV
    fields = list(dict.fromkeys([*_HEAD, *(k for r in rows for k in r)]))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return path


def acceptance_blocks(doc: dict) -> list:
    """Per case: accepted runs, refusals by category, failed runs, the fraction of accepted
    runs at a delay of 0; a case with runs failed in the plant or by a bug is marked."""
    rows, marked = [], []
    for c in doc["cases"]:
        fr = c["failed_runs"]
        refused = ", ".join(f"{k} {n}" for k, n in c["refused"].items()
                            if k not in acceptance.FAILED) or "-"
        failed = ("-" if not fr["count"] else
                  ", ".join(f"{k} {n}" for k, n in fr["kinds"].items())
                  + f" (first: {fr['first_reason']})")
        mark = " (FAILED RUNS)" if fr["loud"] else ""
        if mark:
            marked.append(case_name(c))
        tau0 = c["tau_zero_fraction"]
        rows.append([case_name(c) + mark, f"{c['converged']}/{c['runs']}", refused, failed,
                     "n/a" if tau0 is None else f"{tau0:.0%}"])
    out = [Heading(2, "Acceptance of estimates"),
           Paragraph(spans("Every estimate passes the bench's one rule before it counts (",
                           code("bench/score/acceptance.py"), "): finite, stable, minimum "
                           "phase where the form says so, poles within the fit band, no "
                           "parameter on an artificial bound (a delay of 0 is physical and "
                           "counts), delay shorter than the record, standard errors finite and "
                           "positive. Refused estimates keep their values in the store and in ",
                           code(RUNS_CSV), "; statistics and levels never see them.")),
           Table(["case", "accepted", "refused: reason", "failed runs", "accepted at tau = 0"],
                 rows)]
    if marked:
        out.append(Paragraph(f"Cases with runs failed in the plant or by a bug of the "
                             f"identifier: {', '.join(marked)}."))
    return out
