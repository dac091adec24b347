"""A study's result document (the documented ``run --json``), computed from its store alone, and the
provenance of the process that made the numbers."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np

from bench.score.stats import STAT_KEYS, case_stats, finite
from bench.study.store import SCHEMA_VERSION, Store

__all__ = ["result_document", "provenance", "study_runs"]


def provenance() -> dict:
    """Commit (and whether bench/, models/ or scenarios/ differ from it), package versions and
    Python of the process that made the results."""
    here = Path(__file__).resolve().parents[2]  # the repository
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=here, timeout=5).stdout.strip() or None
        # what makes the numbers: the code, the plant models, the scenarios (not the reports)
        dirty = bool(commit) and bool(subprocess.run(
            ["git", "status", "--porcelain", "--", "bench", "models", "scenarios"],
            capture_output=True, text=True, cwd=here, timeout=5).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, False
    versions = {}
    for pkg in ("numpy", "scipy", "control", "jsbsim", "fmpy", "loes-bench"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {"commit": commit, "uncommitted_changes": dirty, "python": sys.version.split()[0],
            "packages": versions}


def _median_extra(runs, key):
    x = finite(r["extra"].get(key) for r in runs if r["converged"])
    return float(np.median(x)) if len(x) else None


def study_runs(store: Store, case_index: int | None = None) -> list[dict]:
    """The runs of the study's last ``seeds`` (run index below it): what its reports and its
    export count; a store resumed with fewer seeds keeps its other runs, unreported."""
    seeds = store.meta().get("seeds")
    return [r for r in store.runs(case_index) if seeds is None or r["run_index"] < seeds]


def result_document(store: Store) -> dict:
    """The documented ``run --json`` document, computed from the store alone (the runs of the
    study's last ``seeds``; a store resumed with fewer seeds keeps its other runs)."""
    meta = store.meta()
    cases = []
    for c in store.cases():
        runs = study_runs(store, c["case_index"])
        truth = c["truth"]
        secs = [r["seconds"] for r in runs]
        cases.append({
            "params": c["params"], "label": c["label"],
            "truth": {k: truth[k] for k in (*STAT_KEYS, "cost")} | {
                k: truth.get(k) for k in ("b1", "b0", "a1", "a0", "criterion", "band_rad_s",
                                          "points")},
            "truth_complex_ls": c["info"].get("truth_complex_ls"),
            "runs": len(runs), "converged": sum(r["converged"] for r in runs),
            "stats": case_stats(runs, truth, c["info"].get("crlb"), c["info"].get("crlb_band")),
            "seconds_per_run": float(np.mean(secs)) if secs else None,
            "failures": sorted({r["reason"] for r in runs if not r["converged"]}),
            "fit_cost_ratio_median": _median_extra(runs, "fit_cost_ratio"),
            "plant_info": c["info"].get("clean_info", {}),
            "rest_at_end": c["info"].get("rest_at_end"),
        })
    return {"schema_version": SCHEMA_VERSION, "scenario": meta.get("scenario"),
            "scenario_digest": meta.get("scenario_digest"), "seed": meta.get("seed"),
            "seeds": meta.get("seeds"), "provenance": meta.get("provenance"), "cases": cases}
