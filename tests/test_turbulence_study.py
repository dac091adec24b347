"""Turbulence in scenarios, runs and studies: the [turbulence] table, per-run gusts, reports."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench import identify, scenario
from bench.cli import main
from bench.errors import ScenarioError
from bench.noise import run_rng
from bench.report import tables
from bench.study import harness
from bench.study.prepare import NO_CRLB_IN_TURBULENCE, prepare
from bench.study.results import result_document
from bench.study.store import Store
from bench.turbulence import SEVERITIES, intensity_and_scale
from tests.conftest import ROOT

F14_3211 = ROOT / "scenarios" / "f14_3211.toml"
AT_500_FT = "\n[plant.flight_condition]\naltitude_m = 152.4\n"


def _with(extra: str, matrix: str | None = None, name: str = "f14_turbulence.toml"):
    text = F14_3211.read_text()
    if matrix is not None:
        text = text.replace('"noise.level" = [0.0, 0.1, 0.2, 0.3]', matrix)
    return text + extra, ROOT / "scenarios" / name


def _load(extra: str, matrix: str | None = None):
    return scenario.loads(*_with(extra, matrix))


def _study(sc, out, seeds):
    with harness.open_store(sc, out, resume=False, fresh=False) as store:
        harness.run_study(sc, seeds, store)
        return result_document(store), store.runs()


def _strip(doc, runs):
    cases = [{k: v for k, v in c.items() if k != "seconds_per_run"} for c in doc["cases"]]
    return cases, [{k: v for k, v in r.items() if k != "seconds"}
                   | {"extra": {k: v for k, v in r["extra"].items() if k != "simulate_seconds"}}
                   for r in runs]


def test_severity_none_is_no_table_bit_for_bit(tmp_path):
    plain = scenario.load(F14_3211)
    none = _load('\n[turbulence]\nseverity = "none"\n')
    matrixed = _load("", '"noise.level" = [0.0, 0.1, 0.2, 0.3]\n'
                         '"turbulence.severity" = ["none"]')
    assert plain.digest == none.digest
    assert [c.record_key for c in plain.cases] == [c.record_key for c in none.cases] \
        == [c.record_key for c in matrixed.cases]
    assert [c.truth_key for c in plain.cases] == [c.truth_key for c in none.cases]
    assert all(c.calm for c in none.cases)
    assert _strip(*_study(plain, tmp_path / "plain", 3)) == _strip(*_study(none, tmp_path / "n", 3))


def test_a_severity_changes_the_digest_and_the_record_key_but_not_the_truth():
    calm = _load(AT_500_FT)
    light, severe = (_load(f'\n[turbulence]\nseverity = "{s}"\n' + AT_500_FT)
                     for s in ("light", "severe"))
    assert len({calm.digest, light.digest, severe.digest}) == 3
    # the gust path shapes a turbulent record; the severity does not enter its key (common
    # random numbers: run k has the same gust seed at every severity)
    assert light.cases[0].record_key != calm.cases[0].record_key
    assert light.cases[0].record_key == severe.cases[0].record_key
    assert light.cases[0].truth_key == calm.cases[0].truth_key


@pytest.mark.parametrize("extra,message", [
    ('\n[turbulence]\nseverity = "moderat"\n',
     "turbulence.severity: must be one of none, light, moderate, severe, got 'moderat' "
     "(did you mean 'moderate'?)"),
    ("\n[turbulence]\nseverity = 2\n", "turbulence.severity: must be a string, got 2"),
    ('\n[turbulence]\nsevere = "light"\n',
     "turbulence.severe: unknown key (did you mean 'severity'?)"),
])
def test_turbulence_table_is_validated(extra, message):
    with pytest.raises(ScenarioError) as err:
        _load(extra)
    assert str(err.value) == f"{ROOT / 'scenarios' / 'f14_turbulence.toml'}: {message}"


def test_turbulence_must_be_a_table_and_its_matrix_values_are_checked():
    text = 'turbulence = "moderate"\n' + F14_3211.read_text()
    with pytest.raises(ScenarioError, match=r"x.toml: turbulence: must be a table, got 'moder"):
        scenario.loads(text, ROOT / "scenarios" / "x.toml")
    with pytest.raises(ScenarioError, match=r"turbulence.severity: must be one of .* got 'calm'"
                                            r".* \[in 8 cases, e.g."):
        _load(AT_500_FT, '"noise.level" = [0.0, 0.1, 0.2, 0.3]\n'
                         '"turbulence.severity" = ["calm", "light"]')
    with pytest.raises(ScenarioError, match=r"matrix.turbulence.sever: unknown key \(did you "
                                            r"mean 'severity'\?\)"):
        _load("", '"turbulence.sever" = ["light"]')
    assert scenario.key_types("turbulence.severity") is str


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def test_turbulence_on_a_plant_without_a_gust_path_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "no_gust.toml"
    path.write_text(F14_3211.read_text().replace(
        'model = "../models/f14.toml"', 'kind = "tf"\nnum = [2.0]\nden = [1.0, 1.4, 1.0]')
        + '\n[turbulence]\nseverity = "light"\n')
    code, err = _cli(capsys, "validate", path)
    assert code == 2 and "Traceback" not in err
    assert err.splitlines() == [
        f"{path}: turbulence.severity: 'light' needs a plant with a gust path, and this tf plant "
        "has none (give plant.gust_num / plant.gust_den, or severity \"none\")"]


def test_a_gust_path_without_its_flight_condition_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "no_airspeed.toml"
    path.write_text(F14_3211.read_text().replace(
        'model = "../models/f14.toml"',
        'kind = "tf"\nnum = [2.0]\nden = [1.0, 1.4, 1.0]\ngust_num = [-0.01, 0.0]\n'
        'gust_den = [1.0, 1.4, 1.0]\nflight_condition = { altitude_m = 100.0 }')
        + '\n[turbulence]\nseverity = "severe"\n')
    for argv in (("validate", path), ("run", path, "--seeds", 1, "--out", tmp_path / "o")):
        code, err = _cli(capsys, *argv)
        assert code == 2 and "Traceback" not in err, err
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].endswith(
            f"{path}: plant.flight_condition.airspeed_m_s: required for turbulence (it sets the "
            "Dryden gust spectrum)")
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_jsbsim_plant_turbulence_table_stays_valid_and_the_scenario_table_supersedes_it():
    text = (ROOT / "scenarios" / "f16_3211.toml").read_text() + (
        '\n[plant.turbulence]\nmodel = "milspec"\nseverity = 4\nseed = 7\n')
    legacy = scenario.loads(text, ROOT / "scenarios" / "legacy.toml")
    assert all(c.calm for c in legacy.cases)  # one fixed realisation per case, as before
    both = scenario.loads(text + '\n[turbulence]\nseverity = "light"\n',
                          ROOT / "scenarios" / "legacy.toml")
    assert all(not c.calm and c.plant["turbulence"]["model"] == "milspec" for c in both.cases)


def test_runs_share_gust_seeds_across_severities_and_noise_with_calm_runs():
    # MIL-F-8785C below 1000 ft: L_w = h at every severity and sigma_w = 0.1 W20, so run k's
    # gust history at severe is exactly 3x the light one (W20 45 kt against 15 kt)
    matrix = '"noise.level" = [0.1]\n"turbulence.severity" = ["none", "light", "severe"]'
    sc = _load(AT_500_FT, matrix)
    by = {c.turbulence["severity"]: prepare(c, sc.base_dir)
          for c in sc.cases if c.identify["method"] == "czt-eem-oem"}
    calm = by["none"].clean.outputs
    for k in range(3):
        light, severe = (harness._flown(by[s], run_rng(sc.seed, by[s].case.record_key, k))
                         for s in ("light", "severe"))
        ratio = intensity_and_scale("severe", 152.4)[0] / intensity_and_scale("light", 152.4)[0]
        assert ratio == pytest.approx(3.0, rel=1e-12)
        np.testing.assert_allclose(severe.outputs - calm, ratio * (light.outputs - calm),
                                   rtol=1e-9, atol=1e-15)
        assert np.std(light.outputs - calm) > 0.1 * np.std(calm)  # a real gust response
    # the gust seed comes from a child of the run's seed sequence: the noise is the run
    # generator's own first draws, as in a calm run, at the calm record's noise std
    rng = run_rng(sc.seed, by["light"].case.record_key, 0)
    flown = harness._flown(by["light"], rng)
    noisy = harness._measured(rng, by["light"], flown)
    unit = (noisy.outputs - flown.outputs) / (0.1 * np.sqrt(np.mean(calm**2)))
    fresh = run_rng(sc.seed, by["light"].case.record_key, 0)
    np.testing.assert_allclose(unit, fresh.standard_normal(calm.size), rtol=1e-9, atol=1e-9)


def test_crlb_is_not_reported_in_turbulence_and_the_report_has_a_severity_section(tmp_path):
    matrix = '"noise.level" = [0.1]\n"turbulence.severity" = ["none", "moderate"]'
    sc = _load(AT_500_FT, matrix)
    doc, _ = _study(sc, tmp_path, 5)
    for c in doc["cases"]:
        calm = c["params"]["turbulence.severity"] == "none"
        assert (c["stats"]["tau_s"]["crlb_std"] is not None) == calm
    with Store.open_existing(tmp_path) as store:
        infos = {c["params"]["turbulence.severity"]: c["info"] for c in store.cases()}
        written = tables.write_report(store, tmp_path / "report")
    assert infos["moderate"]["crlb_note"] == NO_CRLB_IN_TURBULENCE
    assert "crlb_note" not in infos["none"]
    text = (tmp_path / "report" / "summary.md").read_text()
    assert "## Turbulence: scatter and bias against severity" in text
    section = text.split("## Turbulence: scatter and bias against severity")[1]
    rows = [line.split(" | ")[:2] for line in section.splitlines() if line.startswith("| ")]
    assert [r for r in rows if r[0].lstrip("| ") in identify.REGISTRY] == [
        ["| czt-eem-oem", "none"], ["| czt-eem-oem", "moderate"],
        ["| fft-ls", "none"], ["| fft-ls", "moderate"]]
    assert any(p.name == "report.html" for p in written)


def test_a_calm_study_has_no_severity_section(tmp_path):
    sc = scenario.load(F14_3211)
    doc, _ = _study(sc, tmp_path, 1)
    assert not tables._severity_blocks(doc)


def test_the_turbulence_study_covers_both_plants_every_severity_and_every_method():
    sc = scenario.load(ROOT / "scenarios" / "studies" / "turbulence.toml")
    assert sorted({c.identify["method"] for c in sc.cases}) == sorted(identify.REGISTRY)
    assert {c.turbulence["severity"] for c in sc.cases} == set(SEVERITIES)
    kinds = {c.params["excitation"]: c.plant["kind"] for c in sc.cases}
    assert kinds == {"f14-3211": "tf", "f14-sweep": "tf", "f16-3211": "jsbsim",
                     "f16-sweep": "jsbsim"}
    for c in sc.cases:
        if c.plant["kind"] == "tf":  # 500 ft on approach (models/f14.toml)
            assert c.plant["flight_condition"]["altitude_m"] == 152.4
    assert json.loads(json.dumps(sc.raw))["noise"]["level"] == 0.05


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("LOES_BENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.mark.slow
def test_jsbsim_f16_turbulence_adds_scatter_the_same_in_workers(tmp_path, cache_dir):
    text = (ROOT / "scenarios" / "f16_3211.toml").read_text().replace(
        "amplitude = 0.01 ", "amplitude = 0.05 ").replace(
        '"noise.level" = [0.0, 0.1, 0.2, 0.3]',
        '"noise.level" = [0.0]\n"turbulence.severity" = ["none", "light"]').replace(
        '"identify.method" = ["czt-eem-oem", "fft-ls"]', "")
    sc = scenario.loads(text, ROOT / "scenarios" / "f16_turbulence.toml")
    doc, serial = _study(sc, tmp_path / "serial", 3)
    with harness.open_store(sc, tmp_path / "two", resume=False, fresh=False) as store:
        harness.run_study(sc, 3, store, workers=2, chunk_size=1)
        parallel = store.runs()
    assert _strip(doc, serial)[1] == _strip(doc, parallel)[1]
    by = {c["params"]["turbulence.severity"]: c for c in doc["cases"]}
    assert by["none"]["stats"]["tau_s"]["std"] == 0.0  # the same calm record in every run
    light = [r for r in serial if r["case_index"] == sc.cases[1].index]
    assert len({r["estimate"]["omega_rad_s"] for r in light}) == 3  # each run its own gusts
    # the gusts' scatter in the runs' own estimates (at 3 seeds the acceptance rule may refuse
    # them all, leaving the case's statistics empty)
    assert np.std([r["estimate"]["omega_rad_s"] for r in light]) > 1e-3
