"""The regression gate against the committed baselines (tests/baselines), with reduced seeds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from bench import identify as identifiers
from bench.cli import main
from bench.score.stats import STAT_KEYS
from bench.study import gate
from tests.conftest import ROOT

BASELINES = ROOT / "tests" / "baselines"
SEEDS = 30  # the seeds the baselines were made with (loes-bench check --update)


def _run(capsys, scenario, out, seeds=SEEDS, scenario_text=None, tmp=None):
    path = ROOT / "scenarios" / scenario
    if scenario_text is not None:
        path = tmp / scenario
        path.write_text(scenario_text)
    code = main(["run", str(path), "--seeds", str(seeds), "--out", str(out), "--workers", "1"])
    capsys.readouterr()
    assert code == 0
    return out


def _check(capsys, result, baseline, *extra):
    code = main(["check", str(result), "--baseline", str(baseline), *extra])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", ["f14_3211", "f14_sweep"])
def test_gate_passes_on_the_baseline(capsys, tmp_path, name):
    out = _run(capsys, f"{name}.toml", tmp_path / name)
    code, text, _ = _check(capsys, out, BASELINES / f"{name}.json")
    assert code == 0, text
    assert "-> pass" in text


def test_gate_fails_on_an_injected_regression(capsys, tmp_path, monkeypatch):
    real = identifiers.IDENTIFIERS["czt-eem-oem"]

    def worse(record, settings=None):  # a regression: 10 ms more delay, some scatter in zeta
        est = real(record, settings)
        est.theta = est.theta.copy()
        est.theta[4] += 0.010
        est.theta[2] *= 1 + 0.02 * np.sin(1e3 * float(record.outputs[100]))
        return est

    monkeypatch.setitem(identifiers.IDENTIFIERS, "czt-eem-oem", worse)
    out = _run(capsys, "f14_3211.toml", tmp_path / "worse")
    code, text, _ = _check(capsys, out, BASELINES / "f14_3211.json")
    assert code == 1
    assert "worse" in text and "tau_s |bias|" in text and "-> FAIL" in text


def test_gate_tolerates_seed_noise(capsys, tmp_path):
    # the same scenario with another base seed: other noise, same statistics within tolerance
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text().replace("seed = 2016", "seed = 99")
    scen_dir = tmp_path / "scen"
    scen_dir.mkdir()
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "f14.toml").write_text((ROOT / "models" / "f14.toml").read_text())
    out = _run(capsys, "f14_3211.toml", tmp_path / "other", scenario_text=text, tmp=scen_dir)
    result = json.loads((out / "results.json").read_text())
    assert result["seed"] == 99
    code, table, _ = _check(capsys, out, BASELINES / "f14_3211.json")
    assert code == 0, table


def test_gate_not_comparable_and_missing_baseline(capsys, tmp_path):
    out = _run(capsys, "f14_sweep.toml", tmp_path / "sweep", seeds=3)
    code, _, err = _check(capsys, out, BASELINES / "f14_3211.json")
    assert code == 2 and "not comparable: scenario is 'f14-sweep'" in err
    new_baseline = tmp_path / "baselines" / "new.json"
    code, _, err = _check(capsys, out, new_baseline)
    assert code == 1 and new_baseline.exists() and "created it" in err
    code, _, _ = _check(capsys, out, new_baseline)
    assert code == 0
    code, _, _ = _check(capsys, out, new_baseline, "--update")
    assert code == 0


@pytest.mark.parametrize(("content", "field"), [
    ("[]", "(top level): must be a JSON object"),
    ("{}", "cases: must be a list of cases"),
    ('{"cases": [{"params": {}}]}', "cases[0].runs: must be an integer"),
    ('{"cases": [{"params": {}, "runs": 3, "converged": 3}]}', "cases[0].stats: must hold"),
    ("{nope", "not a JSON baseline"),
    ('{"cases": [{"params": {}, "runs": 3, "converged": -1}]}', "converged: must be an integer"),
    ('{"cases": [{"params": {}, "runs": 3, "converged": 4}]}', "must be at most runs"),
    ('{"cases": [{"params": {}, "runs": 3, "converged": 3, "stats": {"zeta": {"std": "x"}, '
     '"omega_rad_s": {}, "tau_s": {}, "inv_t_theta2_rad_s": {}}}]}',
     "cases[0].stats.zeta.std: must be a number or null"),
])
def test_malformed_baseline_is_one_line_exit_2(capsys, tmp_path, content, field):
    out = _run(capsys, "f14_sweep.toml", tmp_path / "sweep", seeds=2)
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    code, stdout, err = _check(capsys, out, bad)
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and f"{bad}: " in err and field in err
    assert bad.read_text() == content  # the gate never rewrites a baseline it cannot read


# --- the tolerances from the sampling distributions (bench/study/gate.py) on documents made here


def _doc(tau_std, seeds=30, bias=0.01, kurtosis=3.0, error_bar_ratio=None):
    """A one-case result document with the given tau scatter (the other parameters alike)."""
    def block(std):
        return {"mean": 0.1, "std": std, "bias": bias, "rmse": math.hypot(bias, std),
                "error_bar_ratio": error_bar_ratio, "n": seeds, "kurtosis": kurtosis}

    stats = {k: block(0.01) for k in STAT_KEYS} | {"tau_s": block(tau_std)}
    return {"schema_version": 1, "scenario": "toy", "scenario_digest": "d", "seeds": seeds,
            "cases": [{"params": {"noise.level": 0.1}, "runs": seeds, "converged": seeds,
                       "stats": stats}]}


def _tau_std_row(result, baseline, **kw):
    rows = gate.compare(result, baseline, **kw)
    return next(r for r in rows if r["metric"] == "tau_s std")


def test_quoted_case_is_caught_at_30_seeds():
    # issue 17: a tau std of 0.00573 against a baseline of 0.003, 30 seeds each, was "same"
    # (tolerance 0.00346). Independent samples, the whole gate's 1 % shared by Holm: gating tau
    # alone (4 figures) the F-test flags it (two-sided p ~ 8e-4 < 1 % / 4); among the 13 figures
    # of four quantities it does not (8e-4 > 1 % / 13): other seeds see less than the same draws
    # (tests/test_gate_paired.py)
    row = _tau_std_row(_doc(0.00573), _doc(0.003), quantities=["tau_s"])
    assert row["verdict"] == "worse" and row["tolerance"] < 0.00573 - 0.003
    assert row["p"] < 1e-3 and row["pairing"] == "independent"
    assert _tau_std_row(_doc(0.00573), _doc(0.003))["verdict"] == "same"


@pytest.mark.parametrize(("new", "old", "verdict"), [(0.006, 0.003, "worse"),
                                                     (0.003, 0.006, "better")])
def test_a_50_percent_change_of_a_std_at_30_seeds_is_caught(new, old, verdict):
    # the smaller std 50 % below the larger one, both at 30 seeds
    assert _tau_std_row(_doc(new), _doc(old))["verdict"] == verdict


def test_tolerance_shrinks_with_the_seeds_and_grows_with_the_tails():
    tol = {n: _tau_std_row(_doc(0.003, n), _doc(0.003, n))["tolerance"] for n in (10, 30, 100)}
    assert tol[10] > tol[30] > tol[100]
    # F(29, 29) at 1 % / 13 two-sided (Holm's strictest level over the 13 figures: the
    # converged fraction and each quantity's |bias|, std, RMSE): the threshold std ratio
    ratio = math.sqrt(stats.f.isf(gate.ALPHA / 13 / 2, 29, 29))
    assert tol[30] == pytest.approx(0.003 * (ratio - 1), rel=1e-9)
    heavy = _tau_std_row(_doc(0.003, kurtosis=9.0), _doc(0.003, kurtosis=9.0))["tolerance"]
    assert heavy > 1.5 * tol[30]
    # a mean: Welch's t at 29 + 29 degrees of freedom, 0.01 / sqrt(30) each
    rows = gate.compare(_doc(0.003), _doc(0.003))
    bias = next(r for r in rows if r["metric"] == "tau_s |bias|")
    se = math.sqrt(2 * 0.003**2 / 30)
    assert bias["tolerance"] == pytest.approx(stats.t.isf(gate.ALPHA / 13 / 2, 58) * se,
                                              rel=1e-9)


def test_identical_result_is_same_everywhere():
    doc = _doc(0.003, error_bar_ratio=1.1)
    rows = gate.compare(doc, doc)
    assert len(rows) == 1 + 4 * 4 and {r["verdict"] for r in rows} == {"same"}


def _write(tmp_path, name, doc):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_fewer_seeds_than_the_baseline_is_not_comparable(capsys, tmp_path):
    result = _write(tmp_path, "r.json", _doc(0.003, seeds=10))
    baseline = _write(tmp_path, "b.json", _doc(0.003, seeds=30))
    code, out, err = _check(capsys, result, baseline)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "not comparable: seeds: the result has 10 seeds, the baseline 30" in err
    code, out, _ = _check(capsys, result, baseline, "--allow-fewer-seeds")
    assert code == 0 and "-> pass" in out
    # with fewer seeds the tolerance is wider (F(9, 29) instead of F(29, 29))
    few = _tau_std_row(_doc(0.003, 10), _doc(0.003, 30), allow_fewer_seeds=True)
    assert few["tolerance"] > _tau_std_row(_doc(0.003), _doc(0.003))["tolerance"]
    # more seeds than the baseline is comparable, and the quoted case fails through the CLI
    code, out, _ = _check(capsys, _write(tmp_path, "q.json", _doc(0.00573, seeds=40)), baseline,
                          "--quantity", "tau_s")
    assert code == 1 and "tau_s std" in out and "-> FAIL" in out


def test_alpha_out_of_range_is_one_line_exit_2(capsys, tmp_path):
    doc = _write(tmp_path, "r.json", _doc(0.003))
    code, out, err = _check(capsys, doc, doc, "--alpha", "1.5")
    assert code == 2 and out == "" and err.count("\n") == 1 and "--alpha" in err
