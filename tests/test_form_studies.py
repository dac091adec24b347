"""Studies of the roll (p) and Dutch-roll (beta) forms end to end: scenario truth values in the
form's own names, run, the regression gate and tune on each (scenarios/studies/roll.toml,
dutch_roll.toml: plants that are themselves the form)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import pytest

from bench import scenario
from bench.errors import ScenarioError
from tests.conftest import ROOT

STUDIES = ROOT / "scenarios" / "studies"
# the plants' own parameters (the scenario files' [plant] tables)
PLANTS = {"roll": {"l_p": 2.6, "t_r_s": 0.45, "tau_p_s": 0.08},
          "dutch_roll": {"zeta_d": 0.3, "omega_d_rad_s": 2.0, "tau_beta_s": 0.05}}


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_truth_values_take_the_forms_names(tmp_path):
    text = (STUDIES / "roll.toml").read_text()
    assert scenario.load(STUDIES / "roll.toml").cases[0].truth["values"]["t_r_s"] == 0.45
    bad = tmp_path / "roll.toml"
    bad.write_text(text.replace("t_r_s = 0.45, ", ""))
    with pytest.raises(ScenarioError, match=re.escape(
            "truth.values: must give exactly l_p, t_r_s, tau_p_s (the parameters of form 'p')")):
        scenario.load(bad)
    pitch = tmp_path / "pitch_names.toml"
    pitch.write_text(text.replace("values = { l_p = 2.6, t_r_s = 0.45, tau_p_s = 0.08 }",
                                  "values = { b1 = 1.0, b0 = 0.5, a1 = 1.4, a0 = 1.0, "
                                  "tau_s = 0.05 }"))
    out = _cli("validate", pitch)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "truth.values: must give exactly l_p, t_r_s, tau_p_s" in out.stderr


@pytest.mark.slow
@pytest.mark.parametrize("name", ["roll", "dutch_roll"])
def test_form_study_runs_gates_and_tunes(tmp_path, name):
    out = tmp_path / name
    run = _cli("run", STUDIES / f"{name}.toml", "--seeds", 3, "--out", out, "--json", "-")
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    free = next(c for c in doc["cases"] if c["params"]["noise.level"] == 0.0)
    assert list(free["stats"])[:2] == list(PLANTS[name])[:2]  # the form's quantities
    assert free["truth"]["form"] in ("p", "beta") and free["converged"] == free["runs"] == 3
    for key, value in PLANTS[name].items():  # noise-free: the plant itself (issue 21)
        mean = free["stats"][key]["mean"]
        if key.startswith("tau"):
            assert abs(mean - value) < 1e-3, (key, mean)  # within 1 ms
        else:
            assert abs(mean / value - 1) < 5e-3, (key, mean)  # within 0.5 %
        assert {"robust_std", "error_bar_ratio_robust", "coverage_95",
                "std_error_median"} <= set(free["stats"][key])
    summary = (out / "summary.md").read_text()
    assert "robust ratio" in summary and "MIL-F-8785C" in summary
    baseline = tmp_path / "baseline.json"
    assert _cli("check", out, "--baseline", baseline, "--update").returncode == 0
    check = _cli("check", out, "--baseline", baseline)
    assert check.returncode == 0, check.stderr
    assert list(json.loads(baseline.read_text())["cases"][0]["stats"]) == list(
        free["stats"])
    pulse = scenario.load(STUDIES / f"{name}.toml").cases[0].input_params["pulse_s"]
    tune = _cli("tune", STUDIES / f"{name}.toml", "--vary",
                f"input.pulse_s={pulse},{2 * pulse}", "--mc-seeds", 0, "--out",
                tmp_path / "tune", "--json", "-")
    assert tune.returncode == 0, tune.stderr
    tuned = json.loads(tune.stdout)
    assert set(tuned["weights"]) <= set(free["stats"]) and tuned["best"] is not None
    assert all(c["feasible"] for c in tuned["candidates"])
    shutil.rmtree(out)
