"""Scenario loading and validation: every problem, one line each, naming file, field and rule."""

from __future__ import annotations

import pytest

from bench import scenario
from bench.errors import ScenarioError
from tests.conftest import ROOT

BASE = """
schema_version = 1
name = "t"
seeds = 3
[plant]
kind = "tf"
num = [0.4, 0.1]
den = [1.0, 0.9, 2.0]
delay_s = 0.1
[input]
kind = "3211"
pulse_s = 1.0
[record]
duration_s = 20.0
"""


def _load(text, name="s.toml"):
    return scenario.loads(text, ROOT / "scenarios" / name)


def _problems(text) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        _load(text)
    return str(info.value).splitlines()


def test_shipped_scenarios_are_valid():
    for path in sorted((ROOT / "scenarios").rglob("*.toml")):
        sc = scenario.load(path)
        assert sc.cases, path


def test_table2_matrix():
    sc = scenario.load(ROOT / "scenarios" / "table2.toml")
    assert len(sc.cases) == 2 * 7 * 2 and sc.seeds >= 100
    kinds = {(c.params["excitation"], c.input["kind"], c.record["duration_s"]) for c in sc.cases}
    assert kinds == {("3211", "3211", 30.0), ("sweep", "sweep", 50.0)}
    # the noise of a record does not depend on the method or the noise level (common draws)
    keys = {c.params["excitation"]: c.record_key for c in sc.cases}
    assert all(c.record_key == keys[c.params["excitation"]] for c in sc.cases)


def test_defaults_and_model_file():
    sc = scenario.load(ROOT / "scenarios" / "f14_3211.toml")
    c = sc.cases[0]
    assert c.plant["gain"] == 1.034 and c.plant["flight_condition"]["category"] == "C"
    assert c.record["rate_hz"] == 32.0 and c.identify["points"] == 200


@pytest.mark.parametrize("change,expected", [
    ("[noise]\nlevle = 0.1\n", "s.toml: noise.levle: unknown key (did you mean 'level'?)"),
    ("[noise]\nlevel = 'high'\n", "s.toml: noise.level: must be a number, got 'high'"),
    ("[noise]\nlevel = -0.1\n", "s.toml: noise.level: from 0 to 1.0, got -0.1"),
    ("[identify]\nmethod = 'czt-oem'\n", "identify.method: must be one of czt-eem-oem, fft-ls, "
                                         "cifer-mil, time-oe, got 'czt-oem' (did you mean "
                                         "'czt-eem-oem'?)"),
    ("[identify]\nband_rad_s = [10.0, 0.1]\n", "identify.band_rad_s: must be [lo, hi] in rad/s, "
                                               "increasing and positive, got [10.0, 0.1]"),
    ("[identify]\nband_rad_s = [0.1, 200.0]\n", "must be below the Nyquist frequency"),
    ("[truth]\ncriterion = 'values'\nvalues = { b1 = 1.0 }\n", "truth.values: must give exactly"),
    ("[matrix]\n'noise.lvl' = [0.1]\n", "matrix.noise.lvl: unknown key (did you mean 'level'?)"),
    ("[matrix]\n'noise.level' = []\n", "must be a non-empty list"),
])
def test_bad_values(change, expected):
    problems = _problems(BASE + change)
    assert any(expected in p for p in problems), problems


def test_missing_fields_and_all_problems_at_once():
    text = BASE.replace('name = "t"\n', "").replace('kind = "3211"', 'kind = "3121"')
    problems = _problems(text + "[noise]\nlevel = -1.0\n")
    assert f"{ROOT / 'scenarios' / 's.toml'}: name: missing (required)" in problems
    joined = "\n".join(problems)
    assert "noise.level: from 0 to 1.0, got -1.0" in joined
    assert "input.kind: must be one of 3211, doublet, pulse, step, sweep" in joined
    assert "got '3121'" in joined


def test_missing_model_file_and_unknown_plant_kind():
    text = BASE.replace('kind = "tf"\nnum = [0.4, 0.1]\nden = [1.0, 0.9, 2.0]\ndelay_s = 0.1',
                        'model = "nowhere.toml"')
    assert any("plant.model: no such file" in p for p in _problems(text))
    text = BASE.replace('kind = "tf"', 'kind = "tff"')
    assert any("plant.kind: must be one of tf, jsbsim, fmu, got 'tff' (did you mean 'tf'?)" in p
               for p in _problems(text))


def test_unstable_plant_and_input_longer_than_record():
    assert any("unstable" in p for p in _problems(BASE.replace("[1.0, 0.9, 2.0]",
                                                               "[1.0, -0.9, 2.0]")))
    assert any("input: the 3211 input ends at 8 s, after record.duration_s = 5" in p
               for p in _problems(BASE.replace("duration_s = 20.0", "duration_s = 5.0")))


def test_bad_case_names_the_case():
    problems = _problems(BASE + "[matrix]\n'input.pulse_s' = [1.0, 4.0]\n")
    assert any("[in case input.pulse_s=4.0]" in p for p in problems)


def test_not_toml():
    assert _problems("name = [")[0].startswith(str(ROOT / "scenarios" / "s.toml")
                                                + ": not valid TOML")


def test_matrix_mixing_tables_and_values_and_dotted_group_names():
    problems = _problems(BASE + "[matrix]\n'noise.level' = [0.1, {label = 'a'}]\n")
    assert any("mixes tables and plain values" in p for p in problems)
    text = BASE + "[[matrix.'noise.level']]\nlabel = 'a'\n'input.pulse_s' = 1.0\n"
    assert any("is named by a plain word" in p for p in _problems(text))


def test_limits_and_explicit_truth_values():
    assert any("identify.points: from 8 to 4000" in p
               for p in _problems(BASE + "[identify]\npoints = 100000000\n"))
    assert any("must be one of" not in p and "name: letters, digits" in p
               for p in _problems(BASE.replace('name = "t"', 'name = "../../x"')))
    sc = _load(BASE + "[truth]\nvalues = { b1 = 0.4, b0 = 0.1, a1 = 0.9, a0 = 2.0, "
                      "tau_s = 0.1 }\n")
    assert sc.cases[0].truth["criterion"] == "values"  # CONTRACT: "or explicit values"
    assert any("set criterion = \"values\"" in p for p in _problems(
        BASE + "[truth]\ncriterion = 'mil-std-1797a'\nvalues = { b1 = 0.4, b0 = 0.1, a1 = 0.9, "
               "a0 = 2.0, tau_s = 0.1 }\n"))
