"""Input design: new input kinds, predicted accuracy against Monte Carlo, and ``tune``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bench import scenario
from bench.design import input_study
from bench.design import tune as design
from bench.errors import DataError, ScenarioError
from bench.inputs import (
    make_input,
    multisine_harmonics,
    relative_peak_factor,
    rule_of_thumb_pulse_s,
)
from bench.score.stats import case_stats
from bench.study.harness import run_one

ROOT = Path(__file__).resolve().parent.parent
F14 = ROOT / "scenarios" / "f14_3211.toml"
T = np.arange(30 * 32) / 32.0


# --- inputs ----------------------------------------------------------------------------------

def test_repeated_doublets_and_steps():
    u = make_input("doublets", T, amplitude=1.0, pulse_s=1.0, start_s=1.0, repeats=3, gap_s=2.0)
    assert np.count_nonzero(u > 0) == 3 * 32 and np.count_nonzero(u < 0) == 3 * 32
    assert u.sum() == pytest.approx(0.0)
    assert np.all(u[T >= 1.0 + 3 * 4.0] == 0)            # 3 x (2 pulses + gap)
    s = make_input("steps", T, amplitude=2.0, pulse_s=2.0, start_s=1.0, repeats=3, gap_s=1.0)
    levels = [v for i, v in enumerate(s) if i == 0 or v != s[i - 1]]
    assert levels == [0.0, 2.0, 0.0, -2.0, 0.0, 2.0, 0.0]


@pytest.mark.parametrize("phases", ["schroeder", "min-peak"])
def test_multisine_band_peak_and_rest(phases):
    u = make_input("multisine", T, amplitude=1.5, freq_start_rad_s=0.5, freq_end_rad_s=8.0,
                   period_s=20.0, periods=1, phases=phases, start_s=1.0)
    assert np.all(u[(T < 1.0) | (T >= 21.0)] == 0)
    assert np.max(np.abs(u)) == pytest.approx(1.5, rel=0.01)
    on = u[(T >= 1.0) & (T < 21.0)]
    spectrum = np.abs(np.fft.rfft(on))                    # 640 samples = one period
    k = multisine_harmonics(0.5, 8.0, 20.0)
    assert k[0] == 2 and k[-1] == 25                      # 2 pi k / 20 s in [0.5, 8] rad/s
    outside = np.delete(spectrum, k)
    assert outside.max() < 1e-6 * spectrum[k].min()       # harmonics of 1/T in the band only
    assert spectrum[k].std() < 1e-6 * spectrum[k].mean()  # flat amplitude spectrum


def test_min_peak_phases_beat_schroeder():
    kw = dict(freq_start_rad_s=0.2, freq_end_rad_s=12.0, period_s=20.0, start_s=0.0)
    t = np.arange(20 * 32) / 32.0
    rpf = {p: relative_peak_factor(make_input("multisine", t, phases=p, **kw))
           for p in ("schroeder", "min-peak")}
    assert rpf["min-peak"] < rpf["schroeder"] - 0.05
    assert rpf["min-peak"] == pytest.approx(1.05, abs=0.03)   # measured 1.055
    assert relative_peak_factor(np.sin(2 * np.pi * t / 20.0)) == pytest.approx(1.0, abs=1e-3)


def test_multisine_without_harmonics_in_band():
    with pytest.raises(ValueError, match="no harmonic"):
        multisine_harmonics(1.0, 1.1, 2.0)


def test_csv_input_interpolates_relative_to_base_dir(tmp_path):
    (tmp_path / "stick.csv").write_text("t,x\n1.0,0.0\n2.0,1.0\n3.0,0.0\n")
    u = make_input("csv", T, base_dir=tmp_path, file="stick.csv", amplitude=2.0,
                   time_column="t", value_column="x")
    assert u[T == 1.5][0] == pytest.approx(1.0)           # linear interpolation, times 2
    assert u[T == 2.0][0] == pytest.approx(2.0)
    assert np.all(u[(T < 1.0) | (T > 3.0)] == 0)          # at rest outside the file's span
    with pytest.raises(DataError, match="no column 'q'"):
        make_input("csv", T, base_dir=tmp_path, file="stick.csv", value_column="q")
    with pytest.raises(DataError, match="no such input file"):
        make_input("csv", T, base_dir=tmp_path, file="missing.csv")


def test_rule_of_thumb():
    assert rule_of_thumb_pulse_s("3211", 1.05) == pytest.approx(1.524, abs=1e-3)
    assert rule_of_thumb_pulse_s("doublet", 1.05) == pytest.approx(2.190, abs=1e-3)


def test_new_input_kinds_validate():
    text = F14.read_text().replace('kind = "3211"', 'kind = "doublets"\nrepeats = 4')
    sc = scenario.loads(text, F14)
    assert sc.cases[0].input_params["repeats"] == 4
    long = text.replace("repeats = 4", "repeats = 6")    # 6 x (3 s + 2 s) + 1 s > 30 s
    with pytest.raises(ScenarioError, match="doublets input ends at 31 s"):
        scenario.loads(long, F14)
    bad = F14.read_text().replace('kind = "3211"', 'kind = "multisine"\nphases = "random"')
    with pytest.raises(ScenarioError, match="input.phases: must be one of schroeder, min-peak"):
        scenario.loads(bad, F14)


def test_input_study_has_equal_duration_and_energy():
    sc = scenario.load(ROOT / "scenarios" / "studies" / "inputs_f14.toml")
    assert input_study.input_energy_problems(sc) == []
    assert len({r["label"] for r in input_study.input_table(sc)}) >= 7


# --- --vary ----------------------------------------------------------------------------------

def test_parse_vary():
    assert design.parse_vary("input.pulse_s=1.0:2.0:0.25") == (
        "input.pulse_s", [1.0, 1.25, 1.5, 1.75, 2.0])
    assert design.parse_vary("input.repeats=2:4:1") == ("input.repeats", [2, 3, 4])
    assert design.parse_vary("input.kind=3211,doublet") == ("input.kind", ["3211", "doublet"])


@pytest.mark.parametrize("spec,match", [
    ("input.pulse_s", "must be KEY=LO:HI:STEP"),
    ("input.pulse=1:2:0.5", "unknown key .*did you mean 'pulse_s'"),
    ("wing.span=1:2:1", "must name TABLE.KEY"),
    ("input.pulse_s=2:1:0.5", "LO must not exceed HI"),
    ("input.pulse_s=1:2:0", "STEP must be positive"),
    ("input.pulse_s=1:2:-1", "STEP must be positive"),
    ("input.pulse_s=a:2:1", "must be numbers"),
    ("input.pulse_s=1:2", "three numbers"),
    ("input.pulse_s=0:100:0.01", "at most 500"),
    ("input.repeats=1:2:0.5", "takes integers"),
])
def test_bad_vary_specs(spec, match):
    with pytest.raises(ScenarioError, match=match) as info:
        design.parse_vary(spec)
    assert len(str(info.value).splitlines()) == 1 and spec in str(info.value)


def test_bad_objective_and_too_many_candidates(tmp_path):
    with pytest.raises(ScenarioError, match="--objective 'fastest': must be one of"):
        design.tune(F14, ["input.pulse_s=1:2:0.5"], objective="fastest", out_dir=tmp_path)
    with pytest.raises(ScenarioError, match="candidates in all; at most 500"):
        design.tune(F14, ["input.pulse_s=1:3:0.01", "record.duration_s=20:30:1"],
                    out_dir=tmp_path)


# --- prediction against Monte Carlo ----------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("params", [{}, {"input.kind": "multisine"}])
def test_predicted_std_matches_monte_carlo(params):
    """Predicted standard errors within 25 % of the Monte Carlo std (150 runs: the std of a
    std estimate is about 6 %), at the F-14 scenario's base case (noise 0.10)."""
    sc = scenario.load(F14)
    cand = design._build(sc, params)
    runs = [run_one(cand.prep, sc.seed, k).to_row() for k in range(150)]
    stats = case_stats(runs, cand.prediction.truth)
    for key in design.ERROR_KEYS:
        ratio = cand.prediction.std[key] / stats[key]["std"]
        assert 0.75 < ratio < 1.25, (key, ratio)
        # the noise-free estimate's bias is the Monte Carlo mean's, within 3 standard errors
        assert abs(cand.prediction.bias[key] - stats[key]["bias"]) < (
            3 * stats[key]["std"] / np.sqrt(150))


# --- tune ------------------------------------------------------------------------------------

@pytest.mark.slow
def test_tuned_3211_lands_near_rule_of_thumb(tmp_path):
    """The classical design problem (equal input energy, fixed sensor noise, information on
    the short-period mode alone) puts the 3-2-1-1 unit pulse near 1.6 / omega."""
    doc = design.tune(F14, ["input.pulse_s=0.8:2.8:0.2"],
                      objective="relative-std:zeta=1,omega=1,tau=0", noise_model="absolute",
                      equal_energy=True, mc_seeds=0, out_dir=tmp_path)
    best = doc["best"]["input.pulse_s"]
    rule = doc["rule_of_thumb"]["input.pulse_s"]
    assert rule == pytest.approx(1.6 / doc["truth"]["omega_rad_s"])
    assert abs(best - rule) <= 0.25 * rule, (best, rule)
    assert abs(best - 1.52) <= 0.25 * 1.52


def test_tune_document_outputs_and_constraints(tmp_path):
    doc = design.tune(F14, ["input.amplitude=0.5:2.0:0.5", "record.duration_s=20:30:10"],
                      max_amplitude=1.2, max_duration_s=25.0, mc_seeds=4, top=2,
                      out_dir=tmp_path, scaling="none", noise_model="relative")
    assert doc["schema_version"] == 1 and doc["scenario"] == "f14-3211"
    assert doc["objective"] == "relative-error"
    cands = doc["candidates"]
    assert len(cands) == 8
    for c in cands:
        ok = c["params"]["input.amplitude"] <= 1.2 and c["params"]["record.duration_s"] <= 25
        assert c["feasible"] is ok and isinstance(c["objective"], float)
    assert doc["best"]["input.amplitude"] <= 1.2 and doc["best"]["record.duration_s"] == 20.0
    feasible = [c["feasible"] for c in cands]
    assert feasible == sorted(feasible, reverse=True)          # infeasible ranked last
    assert [c["objective_source"] for c in cands[:2]] == ["monte-carlo"] * 2
    json.dumps(doc)
    for p in doc["outputs"]["plot"]:
        assert Path(p).stat().st_size > 0
    tuned = scenario.load(doc["outputs"]["scenario"])       # ready to use from out_dir
    assert tuned.cases[0].input["amplitude"] == doc["best"]["input.amplitude"]
    assert tuned.cases[0].record["duration_s"] == 20.0
    table = design.format_table(doc)
    assert "rank" in table.splitlines()[1] and "no: peak input" in table
    # how far each candidate's record is from rest at its end (bench/rest.py, issue 23), in the
    # document and in the table
    rest = [c["predicted"]["rest_at_end"] for c in cands if c.get("predicted")]
    assert rest and all(r["end_value_fraction"] >= 0 and r["at_rest"] in (True, False)
                        for r in rest)
    assert "end % peak" in table.splitlines()[1]


def test_limit_fraction_constraint(tmp_path, monkeypatch):
    """A plant reporting a fraction of samples on an actuator limit: candidates above the
    maximum are infeasible (the tf plant reports none, so one is faked from the amplitude)."""
    real = design.predict

    def with_limits(case, base_dir, prep=None):
        pred = real(case, base_dir, prep)
        pred.limit_fraction = design.limit_fraction(
            {"rate_limit_fraction": 0.1 * case.input["amplitude"],
             "position_limit_fraction": float("nan")})
        return pred

    monkeypatch.setattr(design, "predict", with_limits)
    doc = design.tune(F14, ["input.amplitude=1:3:1"], max_limit_fraction=0.25, mc_seeds=0,
                      out_dir=tmp_path, scaling="none")
    by_amp = {c["params"]["input.amplitude"]: c for c in doc["candidates"]}
    assert by_amp[1]["feasible"] and by_amp[2]["feasible"] and not by_amp[3]["feasible"]
    assert "actuator limit" in by_amp[3]["violations"][0]
    assert design.limit_fraction({"trim_alpha": 1.0}) is None


def test_invalid_candidates_are_infeasible_not_fatal(tmp_path):
    doc = design.tune(F14, ["input.pulse_s=3.0:5.0:1.0"], mc_seeds=0, out_dir=tmp_path)
    by_p = {c["params"]["input.pulse_s"]: c for c in doc["candidates"]}
    assert by_p[3.0]["feasible"]
    assert not by_p[5.0]["feasible"] and "ends at 36 s" in by_p[5.0]["error"]


@pytest.mark.slow
def test_limit_fraction_constraint_on_the_rate_limited_fmu(tmp_path):
    """The pitch FBW FMU reports its fraction of samples on the rate limit: larger doublets
    spend more time there and break the constraint."""
    path = ROOT / "scenarios" / "fmu_pitch_rate_limit.toml"
    if not (ROOT / "build" / "fmu" / "pitch_fbw.fmu").exists():
        pytest.skip("FMU not built (python -m bench.tools.fmu_build)")
    doc = design.tune(path, ["input.amplitude=0.25:1.0:0.25"], max_limit_fraction=0.05,
                      mc_seeds=0, out_dir=tmp_path, scaling="none")
    by_amp = {c["params"]["input.amplitude"]: c for c in doc["candidates"]}
    assert by_amp[0.25]["limit_fraction"] == 0.0 and by_amp[0.25]["feasible"]
    assert by_amp[1.0]["limit_fraction"] > 0.05 and not by_amp[1.0]["feasible"]
    assert doc["best"]["input.amplitude"] <= 0.5
    scenario.load(doc["outputs"]["scenario"])     # its FMU and reference paths rebased


def test_tune_rejects_range_on_text_key_and_nonpositive_limits(capsys):
    from bench.cli import main

    scen = str(Path(__file__).resolve().parent.parent / "scenarios" / "f14_3211.toml")
    assert main(["tune", scen, "--vary", "input.kind=1:2:1"]) == 2
    assert "takes text values" in capsys.readouterr().err
    assert main(["tune", scen, "--vary", "input.pulse_s=1:2:0.5", "--max-amplitude", "-1"]) == 2
    assert "--max-amplitude: must be positive" in capsys.readouterr().err
    assert main(["tune", scen, "--vary", "input.pulse_s=1:2:0.5",
                 "--max-limit-fraction", "0.1"]) == 2
    assert "reports no actuator limits" in capsys.readouterr().err


# --- tune as a flight test: absolute noise, excursion limits ----------------------------------

def test_excursions_theta_is_the_integral_of_q():
    from bench.plants.base import Simulation

    t = np.arange(65) / 32.0
    q = np.where((t >= 0.5) & (t < 1.5), 0.2, 0.0)      # 1 s at 0.2 rad/s: theta 0.2 rad
    sim = Simulation(t, np.where(q > 0, -3.0, 0.0), q,
                     channels={"a": 0.1 + 0.5 * q, "n": 1.0 - 2 * q})
    exc = design.excursions(sim, 1 / 32.0, {"alpha": "a", "nz": "n"})
    assert exc["stick"] == 3.0 and exc["q"] == 0.2
    assert exc["theta"] == pytest.approx(0.2)
    assert exc["alpha"] == pytest.approx(0.1) and exc["nz"] == pytest.approx(0.4)  # from trim
    assert set(design.excursions(sim, 1 / 32.0, {})) == {"stick", "q", "theta"}


def test_error_split_adds_up_to_the_relative_error():
    truth = {"zeta": 0.5, "omega_rad_s": 2.0, "tau_s": 0.1}
    bias = {"zeta": 0.03, "omega_rad_s": 0.0, "tau_s": -0.004}
    std = {"zeta": 0.04, "omega_rad_s": 0.1, "tau_s": 0.003}
    w = {"zeta": 1.0, "omega_rad_s": 1.0, "tau_s": 2.0}
    split = design.error_split(bias, std, truth, w)
    total = design.relative_error({k: np.hypot(bias[k], std[k]) for k in w}, truth, w)
    assert split["bias"] + split["variance"] == pytest.approx(total)
    # zeta: e = 0.05, 0.018 of it bias, 0.032 variance; omega all variance; tau e = 0.005
    assert split["bias"] == pytest.approx((0.018 / 0.5 + 2 * 0.0032 / 0.1) / 4)


def test_default_tune_is_a_flight_test(tmp_path):
    """No option: noise fixed in output units at the scenario input's own noise, each
    candidate scaled to its excursion limits (the scenario input's peaks), binding named."""
    doc = design.tune(F14, ["input.pulse_s=0.5:2.5:1.0"], mc_seeds=0, out_dir=tmp_path)
    cond = doc["conditions"]
    base = design._build(scenario.load(F14), {}).prediction
    sigma = 0.10 * base.output_rms                    # [noise] level 0.10 of f14_3211.toml
    assert cond["noise"]["mode"] == "absolute" and cond["noise"]["std"] == pytest.approx(sigma)
    assert cond["scaling"] == "limits"
    assert set(cond["limits"]) == {"stick", "q", "theta"}    # a tf plant records no alpha, nz
    for ch, lim in cond["limits"].items():
        assert lim["source"] == "scenario input's response"
        assert lim["value"] == pytest.approx(base.excursions[ch])
    for c in doc["candidates"]:
        pred = c["predicted"]
        assert pred["noise_std"] == pytest.approx(sigma)
        use = {ch: pred["excursions"][ch] / lim["value"] for ch, lim in cond["limits"].items()}
        assert max(use.values()) == pytest.approx(1.0, rel=1e-6)   # as large as allowed
        for ch in c["binding_limit"].split("+"):
            assert use[ch] == pytest.approx(1.0, rel=1e-6)
        split = pred["relative_error_split"]
        assert split["bias"] + split["variance"] == pytest.approx(c["objective_predicted"])
    by_p = {c["params"]["input.pulse_s"]: c for c in doc["candidates"]}
    assert by_p[0.5]["binding_limit"] == "stick" and by_p[0.5]["input"]["amplitude"] == 1.0
    assert by_p[2.5]["binding_limit"] == "theta" and by_p[2.5]["input"]["amplitude"] < 1.0
    md = (tmp_path / "tune.md").read_text()
    assert "| binding |" in md and "noise absolute" in md


def test_scenario_noise_std_is_the_fixed_sensor_noise_and_relative_stays(tmp_path):
    text = F14.read_text().replace("level = 0.10 ", "level = 0.0\nstd = 0.003 ").replace(
        '"../models/f14.toml"', repr(str(ROOT / "models" / "f14.toml")))
    path = tmp_path / "f14_std.toml"
    path.write_text(text)
    doc = design.tune(path, ["input.pulse_s=0.5:1.5:1.0"], mc_seeds=0, out_dir=tmp_path)
    assert doc["conditions"]["noise"]["std"] == pytest.approx(0.003)
    assert all(c["predicted"]["noise_std"] == pytest.approx(0.003) for c in doc["candidates"])
    rel = design.tune(F14, ["input.pulse_s=0.5:1.5:1.0"], mc_seeds=0, out_dir=tmp_path,
                      noise_model="relative", scaling="none")
    assert rel["conditions"]["noise"]["mode"] == "relative" and rel["conditions"]["limits"] == {}
    for c in rel["candidates"]:
        assert c["binding_limit"] is None and c["input"]["amplitude"] == 1.0
        pred = c["predicted"]
        assert pred["noise_std"] == pytest.approx(0.10 * pred["output_rms"])
    stds = {c["predicted"]["noise_std"] for c in rel["candidates"]}
    assert len(stds) == 2                                   # each its own output's RMS


def test_given_limit_binds(tmp_path):
    doc = design.tune(F14, ["input.pulse_s=2.0:3.0:1.0"], max_q=0.02, max_theta=1.0,
                      mc_seeds=0, out_dir=tmp_path)
    lim = doc["conditions"]["limits"]
    assert lim["q"] == {"value": 0.02, "unit": design.LIMITS["q"][1], "source": "--max-q"}
    for c in doc["candidates"]:
        assert c["binding_limit"] == "q"
        assert c["predicted"]["excursions"]["q"] == pytest.approx(0.02, rel=1e-6)


def test_default_f14_tune_command(tmp_path, capsys):
    """The issue's command (Monte Carlo off to keep the suite lean: it only reorders the
    predicted top 3)."""
    from bench.cli import main

    out = tmp_path / "doc.json"
    assert main(["tune", str(F14), "--vary", "input.pulse_s=0.25:4.0:0.25", "--mc-seeds", "0",
                 "--out", str(tmp_path), "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["conditions"]["noise"]["mode"] == "absolute"
    assert doc["conditions"]["scaling"] == "limits"
    assert all(c["binding_limit"] for c in doc["candidates"])
    assert "binding" in capsys.readouterr().out


@pytest.mark.parametrize("argv,match", [
    (["--max-q", "0"], "--max-q: must be positive, got 0.0"),
    (["--max-theta", "-1"], "--max-theta: must be positive"),
    (["--max-alpha", "0.1"], "--max-alpha: the tf plant of .* records no alpha"),
    (["--max-nz", "1"], "--max-nz: the tf plant of .* records no nz"),
    (["--equal-energy", "--scaling", "limits"], "--equal-energy: contradicts --scaling"),
])
def test_bad_limits_exit_2_in_one_line(argv, match, capsys, tmp_path):
    from bench.cli import main

    assert main(["tune", str(F14), "--vary", "input.pulse_s=1:2:1", "--mc-seeds", "0",
                 "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and __import__("re").search(match, err), err


def test_amplitude_cannot_be_varied_when_scaled(tmp_path):
    with pytest.raises(ScenarioError, match="--vary input.amplitude: cannot be varied"):
        design.tune(F14, ["input.amplitude=1:2:1"], mc_seeds=0, out_dir=tmp_path)


@pytest.mark.slow
def test_jsbsim_tune_limits_alpha_and_nz(tmp_path):
    """JSBSim records alpha and nz (its CHANNELS): they are limits too."""
    pytest.importorskip("jsbsim")
    doc = design.tune(ROOT / "scenarios" / "f16_3211.toml", ["input.pulse_s=0.45,1.5"],
                      mc_seeds=0, out_dir=tmp_path)
    lim = doc["conditions"]["limits"]
    assert set(lim) == {"stick", "q", "theta", "alpha", "nz"}
    by_p = {c["params"]["input.pulse_s"]: c for c in doc["candidates"]}
    assert by_p[0.45]["input"]["amplitude"] == pytest.approx(0.01)   # the scenario's own
    assert by_p[1.5]["binding_limit"] in lim
    exc = by_p[1.5]["predicted"]["excursions"]
    assert max(exc[ch] / lim[ch]["value"] for ch in lim) == pytest.approx(1.0, rel=1e-5)
