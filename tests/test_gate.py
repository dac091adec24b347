"""The regression gate against the committed baselines (tests/baselines), with reduced seeds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench import identify as identifiers
from bench.cli import main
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
