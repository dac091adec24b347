"""Every document the bench writes is strict JSON (RFC 8259: no NaN or Infinity tokens), also for
the seed counts at which a statistic is undefined (issue 24): every shipped study, whole, with
2, 3 and 5 seeds, exits 0 and writes only strict JSON."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.jsonio import dumps
from bench.score.bandwidth import loes_dropback
from bench.score.stats import case_stats

ROOT = Path(__file__).resolve().parent.parent
STUDIES = sorted([*(ROOT / "scenarios" / "studies").glob("*.toml"),
                  *(ROOT / "scenarios").glob("*.toml")])


def _refuse(token):
    raise ValueError(f"not strict JSON: {token}")


def strict(text: str):
    """``text`` parsed as strict JSON: a NaN, Infinity or -Infinity token raises."""
    return json.loads(text, parse_constant=_refuse)


def test_the_writer_turns_non_finite_numbers_into_null():
    import numpy as np

    doc = {"a": float("nan"), "b": [np.float64("inf"), -math.inf, 1.5], "c": np.array([np.nan])}
    assert strict(dumps(doc)) == {"a": None, "b": [None, None, 1.5], "c": [None]}


def test_a_marginal_loes_has_no_dropback_and_says_why():
    # the turbulence study's median LOES of one case at --seeds 3: a1 ~ 1e-87, a pole on the
    # axis; the step response over the 5e87 s hold is NaN (the fq.json traceback of issue 24)
    out = loes_dropback([0.0487, -0.0266, 7.8e-87, 1.382, 3.4e-85])
    assert out["db_over_qss_s"] is None and out["qpeak_over_qss"] is None
    assert "not finite" in out["reason"]
    strict(dumps(out))


def test_a_case_without_converged_runs_says_why_its_statistics_are_null():
    runs = [{"converged": False, "estimate": {}, "std_error": {}}] * 3
    truth = {"zeta": 0.7, "omega_rad_s": 2.0, "tau_s": 0.1, "inv_t_theta2_rad_s": 0.5}
    stats = case_stats(runs, truth)
    assert stats["zeta"]["mean"] is None
    assert stats["zeta"]["reason"] == "none of 3 runs converged"


# CI runs every shipped study at 3 seeds (the count of the fq.json traceback), but for the four
# whose run alone takes many minutes on 2 cores (480 cases; piloted JSBSim sweeps; 300 s JSBSim
# records; 6 s lateral-pair fits); the whole sweep (2, 3 and 5 seeds, every study: about an hour
# on 2 cores) runs with LOES_BENCH_NIGHTLY=1.
NIGHTLY = bool(os.environ.get("LOES_BENCH_NIGHTLY"))
_COSTLY = {"errorbars_family", "pilot", "f16_rest", "lateral"}
_CASES = [pytest.param(study, seeds, id=f"{study.relative_to(ROOT)}-{seeds}",
                       marks=() if NIGHTLY or (seeds == 3 and study.stem not in _COSTLY) else
                       pytest.mark.skip(reason="the nightly sweep (LOES_BENCH_NIGHTLY=1)"))
          for study in STUDIES for seeds in (2, 3, 5)]


@pytest.mark.slow
@pytest.mark.parametrize(("study", "seeds"), _CASES)
def test_every_shipped_study_writes_strict_json(study, seeds, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", str(study), "--seeds",
                           str(seeds), "--workers", "2", "--out", str(out), "--json", "-"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert strict(proc.stdout)["cases"]
    written = sorted(out.rglob("*.json"))
    assert out / "results.json" in written and out / "fq.json" in written
    for path in written:
        strict(path.read_text())
