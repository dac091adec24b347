"""A study's result document (the documented ``run --json``), computed from its store alone, and the
provenance of the process that made the numbers.

Each case counts its runs by the bench's acceptance rule (``bench.score.acceptance``):
``converged`` the runs whose estimates count, ``refused`` ``{category: n}`` of every run that
does not (``identifier_failed`` and ``bug`` included), ``failed_runs`` the runs that produced no
estimate to judge (simulation failures, ``identifier_failed``, ``bug``: their count, kinds and
first reason, apart from estimates the rule refused), ``tau_zero_fraction`` the fraction of
accepted runs whose delay is 0 (a physical bound, which counts).
"""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np

from bench import forms
from bench.score import acceptance
from bench.score.stats import case_stats, finite
from bench.study.store import SIMULATION, Store

__all__ = ["result_document", "provenance", "study_runs", "DOCUMENT_SCHEMA_VERSION",
           "acceptance_counts", "LOUD_FAILURES", "failure_lines"]

DOCUMENT_SCHEMA_VERSION = 1
"""``schema_version`` of the ``run --json`` document (interface v1; the store has its own)."""
LOUD_FAILURES = (SIMULATION, acceptance.BUG)
"""Failed runs that make ``run`` exit 1 (unless ``--allow-failures``): anything but a
documented identifier failure."""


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


def _truth(form, truth: dict) -> dict:
    """A case's truth in the document: the form's scored quantities and ``cost``, then its other
    parameters, the criterion and its grid (and ``form`` where it is not the q form)."""
    head = {k: truth[k] for k in (*form.scored_names, "cost")}
    rest = [k for k in form.params if k not in head]
    out = head | {k: truth.get(k) for k in (*rest, "criterion", "band_rad_s", "points")}
    return out | ({"form": form.name} if "form" in truth else {})


def result_document(store: Store) -> dict:
    """The documented ``run --json`` document, computed from the store alone (the runs of the
    study's last ``seeds``; a store resumed with fewer seeds keeps its other runs)."""
    meta = store.meta()
    cases = []
    for c in store.cases():
        runs = study_runs(store, c["case_index"])
        truth = c["truth"]
        form = forms.of(truth)
        secs = [r["seconds"] for r in runs]
        cases.append({
            "params": c["params"], "label": c["label"],
            "truth": _truth(form, truth),
            "truth_complex_ls": c["info"].get("truth_complex_ls"),
            "runs": len(runs), "converged": sum(r["converged"] for r in runs),
            "stats": case_stats(runs, truth, c["info"].get("crlb"), c["info"].get("crlb_band"),
                                form),
            "seconds_per_run": float(np.mean(secs)) if secs else None,
            "failures": sorted({r["reason"] for r in runs if not r["converged"]}),
            **acceptance_counts(runs),
            "fit_cost_ratio_median": _median_extra(runs, "fit_cost_ratio"),
            "plant_info": c["info"].get("clean_info", {}),
            "rest_at_end": c["info"].get("rest_at_end"),
        })
    return {"schema_version": DOCUMENT_SCHEMA_VERSION, "scenario": meta.get("scenario"),
            "scenario_digest": meta.get("scenario_digest"), "seed": meta.get("seed"),
            "seeds": meta.get("seeds"), "provenance": meta.get("provenance"), "cases": cases}


def _delays(run) -> tuple[str, ...]:
    form = run["extra"].get("form", forms.DEFAULT_FORM)
    return forms.get(form).delays if form in forms.FORMS else ()


def acceptance_counts(runs: list[dict]) -> dict:
    """A case's ``refused``, ``failed_runs`` and ``tau_zero_fraction`` (module docstring)."""
    refused: dict[str, int] = {}
    for r in runs:
        if r["refusal"] is not None:
            refused[r["refusal"]] = refused.get(r["refusal"], 0) + 1
    failed = [r for r in runs if r["failure"] is not None]
    kinds: dict[str, int] = {}
    for r in failed:
        kinds[r["failure"]] = kinds.get(r["failure"], 0) + 1
    accepted = [r for r in runs if r["accepted"]]
    at_zero = [r for r in accepted
               if any(r["estimate"].get(d) == 0.0 for d in _delays(r))]
    return {"refused": dict(sorted(refused.items())),
            "failed_runs": {"count": len(failed), "kinds": dict(sorted(kinds.items())),
                            "loud": sum(kinds.get(k, 0) for k in LOUD_FAILURES),
                            "first_reason": failed[0]["reason"] if failed else None},
            "tau_zero_fraction": len(at_zero) / len(accepted) if accepted else None}


def failure_lines(doc: dict) -> list[str]:
    """One line per case with failed runs or refused estimates: the failed runs' count, kinds
    and first reason, apart from the estimates the acceptance rule refused."""
    out = []
    for c in doc["cases"]:
        label = c.get("label") or ", ".join(f"{k}={v}" for k, v in c["params"].items())
        fr = c["failed_runs"]
        if fr["count"]:
            kinds = ", ".join(f"{k} {n}" for k, n in fr["kinds"].items())
            out.append(f"{label}: {fr['count']} of {c['runs']} runs failed ({kinds}); first: "
                       f"{fr['first_reason']}")
        refused = {k: n for k, n in c["refused"].items() if k not in acceptance.FAILED}
        if refused:
            out.append(f"{label}: {sum(refused.values())} of {c['runs']} estimates refused by "
                       "the acceptance rule (" + ", ".join(f"{k} {n}"
                                                         for k, n in refused.items()) + ")")
    return out
