"""The JSBSim plant against real JSBSim (no mocks): trim, determinism, linearity, errors, truth.

One module-scoped plant (F-16, 20 000 ft / 300 KCAS, 32 Hz record) serves most tests; the
frequency-response cache lives in a temporary folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from bench.errors import PlantError
from bench.plants.base import Plant
from bench.plants.jsbsim import benchmark, build, validate

ROOT = Path(__file__).resolve().parent.parent
REF = {"kind": "jsbsim", "aircraft": "f16", "altitude_ft": 20000.0, "airspeed_kcas": 300.0}
RATE_HZ = 32.0


@pytest.fixture(scope="module")
def plant(cache_dir):
    return build(REF, ROOT, RATE_HZ)


def grid(seconds: float) -> np.ndarray:
    return np.arange(round(seconds * RATE_HZ) + 1) / RATE_HZ


def unit_3211(time_s: np.ndarray, start_s: float = 1.0, pulse_s: float = 1.0) -> np.ndarray:
    edges = start_s + pulse_s * np.array([0.0, 3.0, 5.0, 6.0, 7.0])
    return np.array([0.0, 1.0, -1.0, 1.0, -1.0, 0.0])[np.searchsorted(edges, time_s, "right")]


def test_plant_protocol_and_description(plant):
    assert isinstance(plant, Plant)
    assert plant.kind == "jsbsim"
    description = plant.describe()
    json.dumps(description)  # JSON-able
    assert description["steps_per_sample"] == 4  # 120 Hz asked at a 32 Hz record -> 128 Hz
    assert description["input_sign"] == -1.0
    assert description["elevator_rate_limit_per_s"] == pytest.approx(2.0 / 0.3)  # f16.xml


def test_model_file_holds_the_reference_condition(cache_dir):
    from_file = build({"kind": "jsbsim", "model": "models/f16.toml"}, ROOT, RATE_HZ)
    assert from_file.describe()["altitude_ft"] == REF["altitude_ft"]
    assert from_file.describe()["airspeed_kcas"] == REF["airspeed_kcas"]
    assert from_file.flight_condition.description.startswith("F-16")


def test_trim_holds_the_flight_condition(plant):
    fc = plant.flight_condition
    # Mach and true airspeed of 300 KCAS at 20 000 ft (standard atmosphere), to 0.1%.
    assert fc.mach == pytest.approx(0.6511, rel=1e-3)
    assert fc.airspeed_m_s == pytest.approx(205.77, rel=1e-3)
    assert fc.altitude_m == pytest.approx(6096.0)
    assert fc.category is None  # no default: a verdict needs it given
    rest = plant.simulate(grid(30.0), np.zeros(grid(30.0).size))
    # A trim leaves only a slow drift: q within 1e-4 rad/s (0.006 deg/s), alpha within 0.01 deg.
    assert np.abs(rest.outputs).max() < 1e-4
    assert rest.info["alpha_peak_excursion_deg"] < 0.01


def test_simulate_is_bit_identical(plant):
    time_s = grid(20.0)
    inputs = 0.01 * unit_3211(time_s)
    first = plant.simulate(time_s, inputs)
    plant.simulate(time_s, -3.0 * inputs)  # a different run in between must leave no trace
    again = plant.simulate(time_s, inputs)
    fresh = build(REF, ROOT, RATE_HZ).simulate(time_s, inputs)
    for other in (again, fresh):
        assert np.array_equal(first.outputs, other.outputs)
        for name, channel in first.channels.items():
            assert np.array_equal(channel, other.channels[name]), name


def test_positive_input_pulls_the_nose_up(plant):
    time_s = grid(5.0)
    sim = plant.simulate(time_s, np.where(time_s >= 1.0, 0.01, 0.0))
    rest = plant.simulate(time_s, np.zeros(time_s.size))
    assert sim.outputs[0] == 0.0
    # output[k] = y(t_k) before inputs[k] acts: the step at 1 s (k = 32) shows from k = 33 on.
    assert np.array_equal(sim.outputs[:33], rest.outputs[:33])
    assert sim.outputs[33] > rest.outputs[33]
    assert sim.outputs[2 * 32] > 0.0
    assert sim.channels["alpha_rad"][-1] > sim.channels["alpha_rad"][0]
    assert sim.channels["nz_g"][2 * 32] > sim.channels["nz_g"][0]
    assert sim.channels["elevator"][-1] < sim.channels["elevator"][0]  # trailing edge up
    assert sim.channels["nz_g"][0] == pytest.approx(1.0, abs=0.01)


def test_small_amplitude_response_scales(plant):
    time_s = grid(30.0)
    big = plant.simulate(time_s, 0.01 * unit_3211(time_s))
    small = plant.simulate(time_s, 0.005 * unit_3211(time_s))
    scale = np.abs(big.outputs).max()
    # 2%: the response is only piecewise linear (aerodynamic tables), see frequency_response.
    assert np.abs(big.outputs - 2.0 * small.outputs).max() <= 0.02 * scale
    assert big.info["rate_limit_fraction"] == 0.0
    assert big.info["position_limit_fraction"] == 0.0


def test_info_reports_actuator_limits(plant, cache_dir):
    time_s = grid(3.0)
    pull = np.where(time_s >= 0.5, 1.0, 0.0)  # full pull: the FCS cannot hold the elevator on
    sim = plant.simulate(time_s, pull)        # its stops, but it moves at its rate limit
    assert 0.0 < sim.info["rate_limit_fraction"] < 0.5
    assert sim.info["position_limit_fraction"] == 0.0
    assert sim.info["nz_peak_excursion_g"] > 1.0
    # Stated limits win over those read from the aircraft file.
    stops = build({**REF, "elevator_limits": [-0.3, 0.3]}, ROOT, RATE_HZ).simulate(time_s, pull)
    assert stops.info["position_limit_fraction"] > 0.0


def test_turbulence_is_seeded(cache_dir):
    rough = build({**REF, "turbulence": {"model": "milspec", "severity": 3}}, ROOT, RATE_HZ)
    time_s = grid(10.0)
    zero = np.zeros(time_s.size)
    one, two, one_again = (rough.simulate(time_s, zero, seed=s).outputs for s in (1, 2, 1))
    assert np.array_equal(one, one_again)
    assert not np.array_equal(one, two)
    assert np.abs(one).max() > 1e-3


@pytest.mark.parametrize(
    ("key", "value", "suggestion"),
    [("input_property", "fcs/elevator-cmd-nrom", "fcs/elevator-cmd-norm"),
     ("output_property", "velocities/q-rad_sek", "velocities/q-rad_sec"),
     ("channels", {"g": "accelerations/n-pilot-z-nrm"}, "accelerations/n-pilot-z-norm")])
def test_misspelt_property_is_refused_with_suggestion(key, value, suggestion):
    field = f"plant.{key}" + (".g" if key == "channels" else "")
    with pytest.raises(PlantError, match=rf"^{field}: .*did you mean .*'{suggestion}'"):
        build({**REF, key: value}, ROOT, RATE_HZ)


def test_unknown_aircraft_is_refused():
    with pytest.raises(PlantError, match=r"plant.aircraft: 'f61' .*did you mean 'f16'"):
        build({**REF, "aircraft": "f61"}, ROOT, RATE_HZ)
    with pytest.raises(PlantError, match=r"plant.aircraft: aircraft folder .* must hold"):
        build({**REF, "aircraft": "./no-such-folder"}, ROOT, RATE_HZ)


def test_aircraft_from_a_user_folder(tmp_path, cache_dir):
    import shutil

    import jsbsim

    folder = tmp_path / "myjet"
    shutil.copytree(Path(jsbsim.get_default_root_dir()) / "aircraft" / "f16", folder)
    (folder / "f16.xml").rename(folder / "myjet.xml")
    table = {**REF, "aircraft": "myjet"}  # relative to base_dir
    user = build(table, tmp_path, RATE_HZ)
    assert user.describe()["aircraft"] == str(folder)
    time_s = grid(5.0)
    inputs = 0.01 * unit_3211(time_s)
    shipped = build(REF, ROOT, RATE_HZ).simulate(time_s, inputs).outputs
    assert np.array_equal(user.simulate(time_s, inputs).outputs, shipped)


@pytest.mark.parametrize(
    ("condition", "named"),
    [({"altitude_ft": 40000.0, "airspeed_kcas": 1.0}, "40000 ft, 1 KCAS"),
     ({"altitude_ft": 20000.0, "mach": 5.0}, "20000 ft, Mach 5")])
def test_impossible_flight_condition_is_refused(condition, named):
    table = {"kind": "jsbsim", "aircraft": "f16", **condition}
    with pytest.raises(PlantError, match=rf"cannot trim aircraft 'f16' at {named}") as error:
        build(table, ROOT, RATE_HZ)
    assert "\n" not in str(error.value)


def test_validate_lists_every_problem():
    table = {"kind": "jsbsim", "aircraft": "f16", "altitude_ft": "high", "airspeed_kts": 300.0,
             "sim_rate_hz": -5.0, "turbulence": {"model": "dryden"},
             "flight_condition": {"category": "D"}}
    problems = validate(table, "s.toml", ROOT)
    assert all(p.startswith("s.toml: plant.") for p in problems)
    text = "\n".join(problems)
    assert "plant.altitude_ft: must be a number" in text
    assert "plant.airspeed_kts: unknown key (did you mean 'airspeed_kcas'?)" in text
    assert "plant.sim_rate_hz: must be in [1, 10000]" in text
    assert "plant.turbulence.model: must be one of" in text
    assert "plant.flight_condition.category: must be one of A, B, C, got 'D'" in text
    assert "give exactly one of airspeed_kcas or mach" in text
    assert validate(REF, "s.toml", ROOT) == []
    assert validate({**REF, "mach": -1.0}, "s.toml", ROOT)[0].startswith("s.toml: plant.mach: ")


def test_record_grid_must_match_the_build_rate(plant):
    time_s = np.arange(100) / 50.0
    with pytest.raises(PlantError, match="uniform with step 1/32"):
        plant.simulate(time_s, np.zeros(100))


def test_nothing_written_and_nothing_printed(tmp_path, monkeypatch, capfd, cache_dir):
    monkeypatch.chdir(tmp_path)
    quiet = build(REF, Path("."), RATE_HZ)
    quiet.simulate(grid(2.0), np.zeros(grid(2.0).size))
    with pytest.raises(PlantError):
        build({**REF, "altitude_ft": 40000.0, "airspeed_kcas": 1.0}, Path("."), RATE_HZ)
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_frequency_response_matches_sine_dwells_and_is_linear(plant, cache_dir):
    """Truth against a time-domain check: a sine dwell through simulate() at 32 Hz.

    The dwell's input is a 32 Hz staircase of A sin(w t_k), whose fundamental is
    A sinc(w T/2) exp(-j w T/2); its output fundamental, fitted over whole periods after 60 s of
    settling, must equal H(w) times that within 1%: with 60 s of settling the phugoid transient
    leaves <= 0.2% (measured against 500 s dwells, which agree with the truth to 0.03%).
    """
    omega = np.array([1.0, 2.0, 5.0])
    response = plant.frequency_response(omega)
    # Halving the amplitude changes it by 3e-4 (measured); 0.3% leaves room without hiding a
    # crossing of a table breakpoint, which moves it by 2-4%.
    assert plant.linearity_deviation < 3e-3
    amplitude, period_s = 0.002, 1.0 / RATE_HZ
    for w, expected in zip(omega, response, strict=True):
        periods = max(2, int(np.ceil(10.0 * w / (2 * np.pi))))
        time_s = grid(60.0 + periods * 2 * np.pi / w)
        sim = plant.simulate(time_s, amplitude * np.sin(w * time_s))
        steady = time_s >= time_s[-1] - periods * 2 * np.pi / w
        basis = np.column_stack([np.sin(w * time_s[steady]), np.cos(w * time_s[steady]),
                                 np.ones(np.count_nonzero(steady))])
        a, b, _ = np.linalg.lstsq(basis, sim.outputs[steady], rcond=None)[0]
        hold = np.sinc(w * period_s / (2 * np.pi)) * np.exp(-0.5j * w * period_s)
        measured = (a + 1j * b) / (amplitude * hold)
        assert abs(measured - expected) <= 0.01 * abs(expected), w
    cached = plant.frequency_response(omega)
    assert np.array_equal(cached, response)
    assert plant.response_info["cached"] is True
    assert list(cache_dir.glob("jsbsim-fr-*.npz"))


def test_benchmark_reports_speeds(cache_dir):
    result = benchmark(seconds=5.0)
    assert result["bare_sim_s_per_wall_s"] > 0.0
    assert 0.0 < result["ratio"] <= result["ratio_excluding_setup"]


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name,methods", [
    ("f16_3211.toml", ("czt-eem-oem", "fft-ls")),
    ("f16_sweep.toml", ("czt-eem-oem", "fft-ls")),
    ("f16_doublet.toml", ("czt-eem-oem",)),  # fft-ls on the doublet: see the test below
])
def test_noise_free_identification_matches_within_the_approximation(scenario_name, methods,
                                                                     cache_dir):
    # issue 7: on noise-free data an identified LOES mismatches the measured response by at
    # most 2x the truth's J (plus 1): the distance to truth is then the LOES approximation
    from bench import scenario
    from bench.study import harness
    from bench.study.prepare import prepare

    sc = scenario.load(ROOT / "scenarios" / scenario_name)
    for case in sc.cases:
        if case.noise["level"] != 0.0 or case.identify["method"] not in methods:
            continue
        prep = prepare(case, sc.base_dir)
        row = harness.run_one(prep, sc.seed, 0).to_row()
        assert row["converged"], row["reason"]
        assert row["extra"]["fit_cost_J"] <= 2 * prep.truth.cost + 1, (case.label, row)


@pytest.mark.slow
def test_fft_ls_on_the_doublet_is_a_poor_match(cache_dir):
    # the traditional fit on the 20 s doublet record (FFT spacing 0.31 rad/s, spectral ratio
    # divided by the doublet's near-zero low-frequency spectrum) misses the criterion above:
    # recorded here so the README's statement stays true, not hidden
    from bench import scenario
    from bench.study import harness
    from bench.study.prepare import prepare

    sc = scenario.load(ROOT / "scenarios" / "f16_doublet.toml")
    case = next(c for c in sc.cases if c.noise["level"] == 0 and c.identify["method"] == "fft-ls")
    prep = prepare(case, sc.base_dir)
    row = harness.run_one(prep, sc.seed, 0).to_row()
    assert row["extra"]["fit_cost_J"] > 2 * prep.truth.cost + 1


def test_integration_slower_than_the_record_is_refused(cache_dir):
    table = {"kind": "jsbsim", "model": str(ROOT / "models" / "f16.toml"), "sim_rate_hz": 10.0}
    with pytest.raises(PlantError, match="sim_rate_hz: 10 Hz is below the record's rate_hz 32"):
        build(table, ROOT / "scenarios", 32.0)


def test_a_trim_the_aircraft_does_not_hold_gives_no_truth(tmp_path, monkeypatch):
    # CONTRACT.md's example condition: JSBSim trims the F-16 there and a 30 s record is linear,
    # but left alone the trimmed aircraft departs after about two minutes, so the long
    # frequency-response experiment measures the departure, not the small-signal response
    table = {"kind": "jsbsim", "aircraft": "f16", "altitude_ft": 10000.0,
             "airspeed_kcas": 400.0, "input_sign": -1.0}
    monkeypatch.setenv("LOES_BENCH_CACHE", str(tmp_path))
    departing = build(table, ROOT, RATE_HZ)
    with pytest.raises(PlantError, match=r"is not a small-signal response: it changes by "
                                         r"\d+% .*limit 5%.*does not hold this trim") as error:
        departing.frequency_response(np.logspace(-1, 1, 8))
    assert "\n" not in str(error.value)
    assert not list(tmp_path.glob("jsbsim-fr-*"))  # nothing cached from the failed experiment


def test_small_signal_check_names_the_cause(plant):
    # the check runs on measured and on cached responses alike; its message tells a departing
    # trim from an amplitude-dependent (nonlinear) response
    base = {"chirp_s": 251.0, "tail_s": 60.0, "trim_run_excursion": 1e-5,
            "perturbation_peak": 1e-4}
    plant._check_small_signal({**base, "linearity_deviation": 3e-4})  # passes
    with pytest.raises(PlantError, match="depends on the amplitude"):
        plant._check_small_signal({**base, "linearity_deviation": 0.2})
    with pytest.raises(PlantError, match="does not hold this trim"):
        plant._check_small_signal({**base, "linearity_deviation": 3.0,
                                   "trim_run_excursion": 11.0})


def test_identify_measures_n_alpha_from_the_records_nz_and_alpha(plant, tmp_path, capsys):
    # a real F-16 record written as flight-test CSV (alpha in degrees, as often recorded):
    # identify's CAP uses the slope of nz on alpha, the same as the harness's measured n/alpha
    import json

    from bench.cli import main
    from bench.study.harness import measured_n_alpha

    time_s = grid(30.0)
    sim = plant.simulate(time_s, 0.01 * unit_3211(time_s, pulse_s=0.45))
    csv = tmp_path / "f16.csv"
    rows = zip(time_s, sim.inputs, sim.outputs, sim.channels["nz_g"],
               np.degrees(sim.channels["alpha_rad"]), strict=True)
    csv.write_text("t,stick,q,nz,aoa_deg\n" + "".join(",".join(f"{v:.17g}" for v in r) + "\n"
                                                      for r in rows))
    code = main(["identify", str(csv), "--time", "t", "--input", "stick", "--output", "q",
                 "--hold", "zoh", "--category", "A", "--nz", "nz", "--alpha", "aoa_deg",
                 "--alpha-unit", "deg", "--json", "-"])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out)
    expected = measured_n_alpha(sim.channels)
    assert 10 < expected < 17  # 13.2 g/rad at 20 000 ft / 300 KCAS (README)
    assert doc["verdict"]["inputs"]["n_alpha_g_per_rad"] == pytest.approx(expected, rel=1e-9)
    assert doc["n_alpha_source"].startswith("measured")
    assert main(["identify", str(csv), "--time", "t", "--input", "stick", "--output", "q",
                 "--nz", "nz"]) == 2
    assert "--nz and --alpha: give both" in capsys.readouterr().err


def test_steady_n_alpha_from_a_pull_up_agrees_with_a_short_step(plant):
    # MIL-F-8785C 6.2: n/alpha is the steady-state nz per alpha at constant speed. The pull-up
    # trims (bench.plants.jsbsim.JsbsimPlant.steady_n_alpha) hold the speed exactly; an
    # independent check is a small elevator step, 2-3 s after it (short period settled, speed
    # not yet moved much by the phugoid): nz and alpha increments at the c.g. The ratio then
    # falls as the speed bleeds off (phugoid), so the check allows 5 %.
    from bench.score.n_alpha import plant_n_alpha

    value, detail = plant.steady_n_alpha()
    assert "pull-up" in detail
    steady = plant_n_alpha(plant)
    assert steady.value == value and steady.source == "plant steady state"
    assert plant_n_alpha(plant) is steady  # cached per plant
    time_s = grid(6.0)
    sim = plant.simulate(time_s, np.where(time_s >= 1.0, 0.005, 0.0))
    window = (time_s >= 3.0) & (time_s < 4.0)
    nz, alpha = sim.channels["nz_g"], sim.channels["alpha_rad"]
    step = (nz[window].mean() - nz[0]) / (alpha[window].mean() - alpha[0])
    assert value == pytest.approx(step, rel=0.05)
