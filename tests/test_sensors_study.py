"""Sensors and the pilot in scenarios and studies: [noise], [noise.input], [pilot] and
[identify] reference validated, and wired into the runs (bench.study.harness.run_one)."""

from __future__ import annotations

import numpy as np
import pytest

from bench import scenario
from bench.cli import main
from bench.errors import PlantError, ScenarioError
from bench.identify import czt_eem_oem
from bench.noise import add_noise, run_rng
from bench.record import Record
from bench.study import harness
from bench.study.prepare import prepare, prepare_all
from tests.conftest import ROOT

# a LOES plant (num, den, delay as the seed paper's eq. 1 form): the truth is exactly this
BASE = """
schema_version = 1
name = "t"
seeds = 3
seed = 7
[plant]
kind = "tf"
num = [2.0, 1.2]
den = [1.0, 2.1, 4.0]
delay_s = 0.1
[input]
kind = "3211"
pulse_s = 1.0
start_s = 1.0
[record]
duration_s = 20.0
[identify]
method = "czt-eem-oem"
band_rad_s = [0.1, 10.0]
[truth]
band_rad_s = [0.1, 10.0]
"""


def _load(text, name="s.toml"):
    return scenario.loads(text, ROOT / "scenarios" / name)


def _problems(text) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        _load(text)
    return str(info.value).splitlines()


@pytest.mark.parametrize("table, field, rule", [
    ('[noise]\nkind = "gauss-markof"', "noise.kind", "did you mean 'gauss-markov'"),
    ('[noise]\nkind = "gauss-markov"\ncorrelation_s = 0.0', "noise.correlation_s",
     "must be positive"),
    ('[noise]\ncorrelation_s = 0.5', "noise.correlation_s", 'only for kind = "gauss-markov"'),
    ("[noise]\nstd = -0.1", "noise.std", "must be >= 0"),
    ("[noise]\nanti_alias_hz = 0", "noise.anti_alias_hz", "must be positive"),
    ("[noise]\nskew = 0.1", "noise.skew", "did you mean 'skew_s'"),
    ('[noise.input]\nkind = "white"\ncorrelation_s = 1.0', "noise.input.correlation_s",
     'only for kind = "gauss-markov"'),
    ("[noise.input]\nlevl = 0.1", "noise.input.levl", "did you mean 'level'"),
    ("[noise]\ninput_level = 0.1\n[noise.input]\nlevel = 0.1", "noise.input_level", "not both"),
    ("[pilot]\ngain = -1.0", "pilot.gain", ""),
    ("[pilot]\nlead_s = 1.0\nlag_s = 0.0", "pilot.lag_s", "proper"),
    ("[pilot]\ndelay = 0.2", "pilot.delay", "did you mean 'delay_s'"),
])
def test_bad_sensor_and_pilot_keys_are_one_line_each(table, field, rule):
    problems = _problems(BASE + table)
    assert len(problems) == 1, problems
    assert problems[0].startswith(str(ROOT / "scenarios" / "s.toml") + f": {field}: ")
    assert rule in problems[0]


def test_bad_reference_and_matrix_keys():
    text = BASE.replace('method = "czt-eem-oem"', 'method = "czt-eem-oem"\nreference = "stick"')
    (problem,) = _problems(text)
    assert ": identify.reference: must be one of input, excitation" in problem
    (problem,) = _problems(BASE + '[matrix]\n"noise.input.levl" = [0.1]')
    assert ": matrix.noise.input.levl: unknown key (did you mean 'level'?)" in problem
    sc = _load(BASE + '[matrix]\n"noise.input.level" = [0.0, 0.1]\n"noise.kind" = '
               '["white", "gauss-markov"]')
    levels = [(c.sensors[1].level if c.sensors[1] else None, c.sensors[0].kind) for c in sc.cases]
    assert levels == [(None, "white"), (None, "gauss-markov"), (0.1, "white"),
                      (0.1, "gauss-markov")]
    assert scenario.key_types("noise.input.level") is float
    assert scenario.key_types("noise.skew_s") is float


def test_pilot_on_a_jsbsim_plant_without_pitch_rate_is_refused_with_one_line(capsys, tmp_path):
    text = (ROOT / "scenarios" / "f16_3211.toml").read_text().replace(
        'model = "../models/f16.toml"',
        'model = "../models/f16.toml"\noutput_property = "aero/alpha-rad"')
    text += "\n[pilot]\nkind = \"attitude\"\n"
    path = ROOT / "scenarios" / "f16_pilot.toml"
    with pytest.raises(ScenarioError) as info:
        scenario.loads(text, path)
    (line,) = str(info.value).splitlines()
    assert line.startswith(f"{path}: plant.output_property: ") and "pitch rate" in line
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE + '[noise]\nkind = "pink"\n')
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "noise.kind: must be one of white, gauss-markov" in err[0]
    assert "Traceback" not in err[0]


def test_default_sensors_draw_exactly_add_noise():
    """The v1 keys through the sensor model give add_noise's records bit for bit, so the run's
    estimate is the estimate of add_noise's record (committed baselines rest on this)."""
    sc = _load(BASE + "[noise]\nlevel = 0.2\ninput_level = 0.05\n")
    prep = prepare(sc.cases[0], sc.base_dir)
    row = harness.run_one(prep, sc.seed, 2).to_row()
    u, y = add_noise(run_rng(sc.seed, prep.case.record_key, 2), prep.clean.inputs,
                     prep.clean.outputs, 0.2, 0.05)
    est = czt_eem_oem.identify(Record(prep.time_s, u, y, prep.clean.hold), prep.case.settings)
    assert row["estimate"] == est.to_dict()["estimate"]
    # [noise.input] level is the same sensor as v1's input_level
    same = _load(BASE + "[noise]\nlevel = 0.2\n[noise.input]\nlevel = 0.05\n")
    prep2 = prepare(same.cases[0], same.base_dir)
    assert harness.run_one(prep2, sc.seed, 2).estimate == row["estimate"]


def test_sensor_keys_leave_v1_digests_and_record_keys():
    plain = _load(BASE + "[noise]\nlevel = 0.2\n")
    explicit = _load(BASE.replace('method = "czt-eem-oem"',
                                  'method = "czt-eem-oem"\nreference = "input"')
                     + "[noise]\nlevel = 0.2\nkind = \"white\"\n")
    assert plain.digest == explicit.digest
    skewed = _load(BASE + "[noise]\nlevel = 0.2\nskew_s = 0.05\n")
    assert skewed.digest != plain.digest
    assert skewed.cases[0].record_key == plain.cases[0].record_key  # common random numbers
    piloted = _load(BASE + "[noise]\nlevel = 0.2\n[pilot]\nkind = \"attitude\"\n")
    assert piloted.cases[0].record_key != plain.cases[0].record_key


def _recorded(text, run_index=0):
    sc = _load(text)
    prep = prepare(sc.cases[0], sc.base_dir)
    rng = run_rng(sc.seed, prep.case.record_key, run_index)
    return prep, harness._measured(rng, prep, harness._flown(prep, rng))


def test_gauss_markov_noise_reaches_the_record_with_its_correlation():
    prep, rec = _recorded(BASE.replace("duration_s = 20.0", "duration_s = 200.0")
                          + '[noise]\nkind = "gauss-markov"\ncorrelation_s = 0.5\nstd = 0.1\n')
    e = rec.outputs - prep.clean.outputs
    r1 = float(e[1:] @ e[:-1] / (e @ e))
    # AR(1) lag-1 correlation exp(-dt / T) = 0.939; 6400 samples of T = 16 samples: the estimate's
    # std is about sqrt((1 - phi^2) / (N / 16)) ~ 0.02
    assert r1 == pytest.approx(np.exp(-1 / 32 / 0.5), abs=0.06)
    assert np.std(e) == pytest.approx(0.1, rel=0.2)
    np.testing.assert_array_equal(rec.inputs, prep.clean.inputs)  # no [noise.input]


def test_output_skew_goes_into_tau():
    """A noise-free record whose output is sampled 2 samples late: tau grows by skew_s."""
    rows = []
    for extra in ("", "[noise]\nskew_s = 0.0625\n"):
        sc = _load(BASE + extra)
        rows.append(harness.run_one(prepare(sc.cases[0], sc.base_dir), sc.seed, 0).to_row())
    d_tau = rows[1]["estimate"]["tau_s"] - rows[0]["estimate"]["tau_s"]
    assert rows[0]["estimate"]["tau_s"] == pytest.approx(0.1, abs=0.01)
    assert d_tau == pytest.approx(0.0625, abs=0.005)


def test_anti_alias_on_both_channels_cancels_in_tau():
    """The same filter on q and on the stick cancels in Y/U once the record says the filtered
    stick is not held; on q alone it adds its low-frequency delay 1 / (omega_c sin(pi / 4))
    (bench.noise; second order, 4 Hz: 56 ms) less the delay's curvature in the band."""
    taus = {}
    for name, extra in (("none", ""), ("q", "[noise]\nanti_alias_hz = 4.0\n"),
                        ("both", "[noise]\nanti_alias_hz = 4.0\n[noise.input]\n"
                                 "anti_alias_hz = 4.0\n")):
        sc = _load(BASE + extra)
        taus[name] = harness.run_one(prepare(sc.cases[0], sc.base_dir), sc.seed, 0).estimate[
            "tau_s"]
    assert taus["both"] == pytest.approx(taus["none"], abs=0.003)
    assert taus["q"] - taus["none"] == pytest.approx(1 / (2 * np.pi * 4.0 * np.sin(np.pi / 4)),
                                                     abs=0.01)


PILOT = BASE + '[pilot]\nkind = "attitude"\nremnant = 0.0\n'


@pytest.mark.parametrize("reference", ["input", "excitation"])
def test_pilot_loop_record_and_both_references_recover_the_plant(reference):
    """Noise-free, remnant-free, still air: the stick is the loop's, not the excitation, and
    both the direct and the excitation-referenced estimate give the open-loop plant's LOES."""
    text = PILOT.replace('method = "czt-eem-oem"',
                         f'method = "czt-eem-oem"\nreference = "{reference}"')
    prep, rec = _recorded(text)
    assert prep.pilot is not None and prep.pilot.gain > 0
    assert set(rec.channels) >= {"excitation", "theta", "pilot_stick"}
    np.testing.assert_array_equal(rec.channels["excitation"], prep.clean.inputs)
    assert np.max(np.abs(rec.inputs - prep.clean.inputs)) > 0.1 * np.max(np.abs(prep.clean.inputs))
    row = harness.run_one(prep, 7, 0).to_row()
    assert row["converged"], row["reason"]
    # the plant is a LOES: b1 = 2, b0 = 1.2, a1 = 2.1, a0 = 4.0, tau 0.1 s; tolerances allow the
    # two-stage model's approximation of the sensitivity (a few per cent)
    est = row["estimate"]
    for key, value in {"b1": 2.0, "b0": 1.2, "a1": 2.1, "a0": 4.0}.items():
        assert est[key] == pytest.approx(value, rel=0.05), key
    assert est["tau_s"] == pytest.approx(0.1, abs=0.01)
    assert row["extra"].get("reference", "input") == reference


def test_pilot_remnant_is_drawn_per_run_and_reproducibly():
    sc = _load(PILOT.replace("remnant = 0.0", "remnant = 0.3") + "[noise]\nlevel = 0.05\n")
    prep = prepare(sc.cases[0], sc.base_dir)
    recs = [harness._measured(run_rng(sc.seed, prep.case.record_key, k), prep,
                            harness._flown(prep, run_rng(sc.seed, prep.case.record_key, k)))
            for k in (0, 0, 1)]
    np.testing.assert_array_equal(recs[0].inputs, recs[1].inputs)
    assert not np.array_equal(recs[0].inputs, recs[2].inputs)
    lean = harness._lean({0: prep})[0]
    assert lean.plant is not None  # a pilot case keeps its plant for the workers


def test_unstable_pilot_loop_is_one_plant_error_before_any_run():
    sc = _load(PILOT.replace("remnant = 0.0", "remnant = 0.0\ngain = 500.0"), name="p.toml")
    with pytest.raises(PlantError, match=r"p\.toml: pilot loop unstable"):
        prepare_all(sc)
