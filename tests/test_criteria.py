"""Criteria as data with their sources: transcriptions, margins, plugins, user boundaries.

The expected values below are typed from the printed tables and figure labels of MIL-F-8785C
(5 November 1980) as the issue #26 review read them against page images: Table IV damping,
the constant-CAP line labels of Figures 1-3, 3.5.3 / Table XIV delays, 3.3.1.4 roll-spiral.
Drawn floors are held to the stated reading uncertainty of their readings.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench import loes
from bench.errors import PluginError
from bench.score import boundaries as bd
from bench.score import criteria as crit
from bench.score import fq, lateral, user_boundaries
from bench.score.verdict import VerdictInputError, verdict
from tests.conftest import ROOT

# --- transcription ------------------------------------------------------------------------------
TABLE_IV = {"A": {1: (0.35, 1.30), 2: (0.25, 2.00), 3: (0.15, math.inf)},
            "B": {1: (0.30, 2.00), 2: (0.20, 2.00), 3: (0.15, math.inf)},
            "C": {1: (0.35, 1.30), 2: (0.25, 2.00), 3: (0.15, math.inf)}}
CAP_LABELS = {"A": {1: (0.28, 3.6), 2: (0.16, 10.0), 3: (0.16, math.inf)},
              "B": {1: (0.085, 3.6), 2: (0.038, 10.0), 3: (0.038, math.inf)},
              "C": {1: (0.16, 3.6), 2: (0.096, 10.0), 3: (0.096, math.inf)}}
# drawn floors: (table, level, key) -> the reading (figure), held within reading uncertainty
DRAWN = {("A", 1, "omega_min_rad_s"): 1.0, ("A", 2, "omega_min_rad_s"): 0.6,
         ("C", 1, "omega_min_rad_s"): 0.853, ("C", 1, "n_alpha_min_g_per_rad"): 2.7,
         ("C", 2, "n_alpha_min_g_per_rad"): 1.7,
         ("C-large", 1, "omega_min_rad_s"): 0.7, ("C-large", 1, "n_alpha_min_g_per_rad"): 2.0,
         ("C-large", 2, "omega_min_rad_s"): 0.4, ("C-large", 2, "n_alpha_min_g_per_rad"): 1.0}
DELAY_3_5_3 = {1: 0.10, 2: 0.20, 3: 0.25}
ROLL_SPIRAL_3_3_1_4 = {1: 0.5, 2: 0.3, 3: 0.15}


def test_every_shipped_boundary_holds_its_table_or_figure_reading():
    for cat, rows in TABLE_IV.items():
        for lv, (low, high) in rows.items():
            assert (bd.DAMPING[cat][lv][0].value, bd.DAMPING[cat][lv][1].value) == (low, high)
    for table in ("A", "B", "C", "C-large"):
        for lv, row in bd.CAP[table].items():
            labels = CAP_LABELS[table if table != "C-large" else "C"][lv]
            assert (row["cap_min"].value, row["cap_max"].value) == labels, (table, lv)
            for key in ("omega_min_rad_s", "n_alpha_min_g_per_rad"):
                v = row[key]
                if (table, lv, key) in DRAWN:
                    assert v.drawn, (table, lv, key)
                    tol = v.reading_uncertainty if v.reading_uncertainty is not None else 0.0
                    assert abs(v.value - DRAWN[(table, lv, key)]) <= tol + 1e-12
    # Category C Level 3: the note's printed 0.6 rad/s, for Classes I, II-C, IV (Figure 3)
    assert bd.CAP["C"][3]["omega_min_rad_s"].value == 0.6
    assert bd.CAP["C"][2]["omega_min_rad_s"].value == 0.0  # the note is Level 3's only
    assert {lv: v.value for lv, v in bd.TIME_DELAY_MAX.items()} == DELAY_3_5_3
    assert {lv: v.value for lv, v in bd.ROLL_SPIRAL_MIN.items()} == ROLL_SPIRAL_3_3_1_4


def test_every_value_agrees_with_its_readings_within_the_reading_uncertainty():
    for where, source, v in bd.all_values():
        assert source.document and source.section, where
        if not v.drawn:
            assert v.reading_uncertainty == 0.0, where
        for name, reading in v.readings:
            tol = v.reading_uncertainty or 0.0
            assert abs(v.value - reading) <= tol + 1e-12, (where, name, reading)


def test_every_registered_criterion_names_its_source():
    found = crit.registered("pitch")
    assert {"damping", "cap", "time_delay", "omega_t_theta2"} <= set(found)
    for name in crit.REGISTRY:
        crit.check_criterion(name, crit.REGISTRY.load(name))  # raises without a source


@pytest.mark.parametrize("source", [None, "", Path("x"), bd.Source("MIL-F-8785C", "1980", "")])
def test_a_criterion_without_a_source_is_refused(source):
    class NoSource:
        name, axis = "nosource", "pitch"

        def judge(self, inputs, condition):
            return None

    obj = NoSource()
    obj.source = source
    with pytest.raises(PluginError, match="criterion 'nosource': source must name"):
        crit.check_criterion("nosource", obj)


# --- margins and sensitivity (the F-14, models/f14.toml) ----------------------------------------
F14 = {"zeta": 0.6118, "omega_rad_s": 1.017, "tau_s": 0.0474, "inv_t_theta2_rad_s": 0.444}


def _f14(n_alpha=2.773, **kw):
    return verdict(F14["zeta"], F14["omega_rad_s"], F14["tau_s"], n_alpha, "C",
                   F14["inv_t_theta2_rad_s"], aircraft_class="IV", airspeed_m_s=61.25, **kw)


def test_f14_cap_level_depends_on_n_alpha_near_2_7():
    cap = _f14().details["cap"]
    assert cap.level == 1
    # at fixed omega_sp: the drawn Level 1 floor 2.7 g/rad, read +- 0.01
    assert cap.margins["n_alpha_g_per_rad"] == pytest.approx(2.773 - 2.7, abs=1e-12)
    flip = next(f for f in cap.flips if f.input == "n_alpha_g_per_rad" and f.at == 2.7)
    assert (flip.below, flip.above, flip.drawn, flip.reading_uncertainty) == (2, 1, True, 0.01)
    # at fixed n/alpha: the drawn omega_sp floor 0.853 rad/s
    assert cap.margins["omega_rad_s"] == pytest.approx(1.017 - 0.853, abs=1e-12)
    # as 1/T_theta2 = g n_alpha / V: the Level changes at 2.7 g / 61.25 m/s
    t = next(f for f in cap.flips if f.input == "inv_t_theta2_rad_s" and f.above == 1)
    assert t.at == pytest.approx(2.7 * 9.80665 / 61.25, rel=1e-12)
    assert cap.boundary_case is None  # 0.073 g/rad from a line read to +- 0.01
    # the airframe's own 1/T_theta2 ~0.4 (n/alpha 2.50, the model file's note) is Level 2
    assert _f14(n_alpha=2.50).criteria["cap"] == 2


@pytest.mark.parametrize(("n_alpha", "case"), [(2.705, True), (2.695, True), (2.72, False)])
def test_a_level_inside_the_reading_uncertainty_is_a_boundary_case(n_alpha, case):
    v = _f14(n_alpha=n_alpha)
    assert (v.details["cap"].boundary_case is not None) is case
    assert bool(v.to_dict()["boundary_cases"]) is case


def test_margin_lines_state_the_cap_margins_with_reading_uncertainty():
    lines = crit.margin_lines(_f14().to_dict()["levels"], names=("cap",))
    text = "\n".join(lines)
    assert "margin +0.073 g/rad in n_alpha_g_per_rad" in text
    assert "a reading of a drawn line +- 0.01" in text
    assert "Level 2 at n_alpha_g_per_rad < 2.7" in text
    assert "margin +0.164 rad/s in omega_rad_s" in text


def test_category_and_class_flips_are_listed():
    flips = [f for f in _f14().details["cap"].flips if f.input == "class"]
    # Classes II-L, III read Figure 3's other floors: still Level 1 here (n/alpha >= 2.0)
    assert all(f.at in ("I", "II-C", "II-L", "III") for f in flips)
    damping = verdict(0.32, 1.0, 0.05, 3.0, "A").details["damping"]
    assert [(f.at, f.above) for f in damping.flips if f.input == "category"] == [("B", 1)]


def test_verdict_json_keys_keep_their_meaning_and_gain_source_and_margin():
    doc = _f14().to_dict()
    assert doc["criteria"] == {"damping": 1, "cap": 1, "time_delay": 1} and doc["level"] == 1
    assert "MIL-F-8785C (5 November 1980) 3.2.2.1.1, Figure 3" in doc["source"]
    assert doc["margin"] is not None
    for name, r in doc["levels"].items():
        assert r["source"] and "margin" in r, name


# --- missing pieces at their boundaries ---------------------------------------------------------
@pytest.mark.parametrize("cls", ["II-L", "III"])
def test_level_2_n_alpha_floor_of_classes_ii_l_and_iii_in_category_c(cls):
    def level(n_alpha):
        return verdict(0.7, 0.5, 0.05, n_alpha, "C", aircraft_class=cls).criteria["cap"]

    assert level(1.0) == 2 and level(1.0 + 1e-9) == 2  # CAP 0.25, omega 0.5 >= 0.4
    assert level(1.0 - 1e-9) == 3  # below the floor: the Level 3 CAP line only


def test_the_0_6_rad_s_note_applies_to_level_3_only():
    # n/alpha 2.0 (above Level 2's 1.7), CAP 0.125: Level 2 below 0.6 rad/s
    assert verdict(0.7, 0.5, 0.05, 2.0, "C", aircraft_class="IV").criteria["cap"] == 2
    # n/alpha 1.5 (below 1.7): Level 3 at 0.6 rad/s and Level 4 below it
    assert verdict(0.7, 0.6, 0.05, 1.5, "C", aircraft_class="IV").criteria["cap"] == 3
    assert verdict(0.7, 0.6 - 1e-9, 0.05, 1.5, "C", aircraft_class="IV").criteria["cap"] == 4


@pytest.mark.parametrize(("product", "level"), [(0.5, 1), (0.5 - 1e-9, 2), (0.3, 2),
                                                (0.3 - 1e-9, 3), (0.15, 3), (0.15 - 1e-9, 4)])
def test_coupled_roll_spiral_requirement_at_its_boundaries(product, level):
    v = lateral.lateral_verdict("A", "IV", zeta_rs=0.5, omega_rs_rad_s=2 * product)
    assert v.criteria["roll_spiral"] == level
    assert v.to_dict()["levels"]["roll_spiral"]["source"].startswith(
        "MIL-F-8785C (5 November 1980) 3.3.1.4")


def test_roll_time_delay_cited_as_4_5_1_5_everywhere():
    from bench import forms

    text = Path(forms.__file__).read_text() + Path(lateral.__file__).read_text()
    assert "4.5.1.3 (roll time delay)" not in text
    assert "4.5.1.5" in bd.LATERAL_SOURCES["roll_time_delay"].note


@pytest.mark.parametrize(("cat", "inv_t", "level"), [
    ("A", 1.0 / 1.5, 1), ("A", 1.0 / 1.4999, 2), ("A", 1.0, 2), ("A", 1.0 / 0.9999, 3),
    ("C", 1.0 / 1.25, 1), ("C", 1.0 / 1.2499, 2)])
def test_omega_t_theta2_beside_the_level_at_its_boundaries(cat, inv_t, level):
    v = verdict(0.7, 1.0, 0.05, 4.0, cat, inv_t, aircraft_class="IV")
    r = v.details["omega_t_theta2"]
    assert r.level == level and not r.in_overall
    assert "SIDPAC" in r.note and "PitchRespCrit" in r.source + r.note
    assert "omega_t_theta2" not in v.criteria  # not folded into the overall Level
    assert bool(v.conflicts()) is (level != v.level)


def test_flight_phase_named_beside_its_category_and_checked():
    assert verdict(0.7, 1.0, 0.05, 4.0, "C", aircraft_class="IV",
                   flight_phase="PA").to_dict()["phase"].startswith("Category C, flight phase PA")
    assert "TO, CT, PA, WO, L" in verdict(0.7, 1.0, 0.05, 4.0, "C",
                                          aircraft_class="IV").to_dict()["phase"]
    with pytest.raises(VerdictInputError, match="flight_phase must be one of TO, CT"):
        verdict(0.7, 1.0, 0.05, 4.0, "C", aircraft_class="IV", flight_phase="CO")


def test_loes_verdict_not_applicable_where_the_mismatch_leaves_the_envelopes():
    w = np.logspace(-1, 1, 60)
    plant = loes.from_modal(0.6, 1.0, 0.5, 0.05)
    wrong = loes.from_modal(0.15, 3.0, 0.5, 0.05)
    inside = fq.mismatch(plant, w, loes.response(plant, w))
    outside = fq.mismatch(wrong, w, loes.response(plant, w))
    assert inside["within_envelopes"] and not outside["within_envelopes"]
    ev = {"truth": {"level": 1}, "fit": {"truth": outside, "median": inside}}
    lines = fq.verdict_lines(ev)
    assert lines[0].startswith("LOES verdict not applicable (truth LOES)")
    assert f"{min(outside['outside_rad_s']):.3g}" in lines[0]
    assert not any("median" in line for line in lines)


# --- user-supplied boundaries -------------------------------------------------------------------
# Made-up regions for the tests (not the standard's): a Level 1 box inside a Level 2 box.
USER = """source = "TEST BOUNDARIES, not a standard: tests/test_criteria.py"
name = "bandwidth"
x = "omega_bw_rad_s"
y = "tau_p_s"
x_unit = "rad/s"
y_unit = "s"

[[region]]
category = ["A", "C"]
level = 1
points = [[1.5, 0.0], [30.0, 0.0], [30.0, 0.15], [1.5, 0.15], [1.5, 0.0]]

[[region]]
category = ["A", "C"]
level = 2
points = [[0.8, 0.0], [30.0, 0.0], [30.0, 0.25], [0.8, 0.25], [0.8, 0.0]]
"""

BAD = """source = ""
x = "omega_bw_rad_s"
y = "tau_p_s"
x_unit = "Hz"
y_unit = "s"

[[region]]
category = "A"
level = 1
points = [[1.5, 0.0], [30.0, 0.0], [30.0, 0.15], [1.5, 0.15]]

[[region]]
category = "A"
level = 2
points = [[0.8, 0.0], [30.0, 0.25], [30.0, 0.0], [0.8, 0.25], [0.8, 0.0]]

[[region]]
category = "C"
level = 2
points = [[0.8, 0.0], [30.0, 0.0], [30.0, 0.25], [0.8, 0.0]]
"""


def test_user_bandwidth_boundaries_give_levels_labelled_with_their_source(tmp_path):
    c = user_boundaries.load(_write(tmp_path / "bw.toml", USER))
    for (wbw, tau_p), level in {(2.0, 0.1): 1, (1.5, 0.15): 1, (1.4, 0.1): 2,
                                (2.0, 0.2): 2, (0.5, 0.1): None}.items():
        r = c.judge({"omega_bw_rad_s": wbw, "tau_p_s": tau_p}, {"category": "A"})
        assert r.level == level, (wbw, tau_p)
        assert r.source == "TEST BOUNDARIES, not a standard: tests/test_criteria.py"
    r = c.judge({"omega_bw_rad_s": 1.3, "tau_p_s": 0.036}, {"category": "C"})
    assert r.level == 2 and r.margin == pytest.approx(-0.2 + 0.4, abs=1e-12)  # to 1.5 / 0.8
    assert c.judge({"omega_bw_rad_s": 1.3, "tau_p_s": 0.03}, {"category": "B"}).level is None


def test_a_malformed_boundaries_file_gives_one_line_per_problem(tmp_path):
    path = _write(tmp_path / "bad.toml", BAD)
    with pytest.raises(user_boundaries.BoundariesError) as err:
        user_boundaries.load(path)
    problems = err.value.problems
    assert any("source: must be a non-empty string" in p for p in problems)
    assert any("x_unit: omega_bw_rad_s is in 'rad/s', got 'Hz'" in p for p in problems)
    assert any("region[0].points: the region is not closed" in p for p in problems)
    assert any("region[1].points: the polygon crosses itself" in p for p in problems)
    assert any("Category C Levels must run 1..2" in p for p in problems)
    proc = _bench(["verdict", "--zeta", 0.7, "--omega", 2.0, "--tau", 0.05, "--n-alpha", 4,
                   "--category", "A", "--boundaries", path], [], tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == len(problems) == 5


def test_nested_levels_are_required(tmp_path):
    text = USER.replace("[[0.8, 0.0], [30.0, 0.0], [30.0, 0.25], [0.8, 0.25], [0.8, 0.0]]",
                        "[[1.6, 0.0], [30.0, 0.0], [30.0, 0.25], [1.6, 0.25], [1.6, 0.0]]")
    with pytest.raises(user_boundaries.BoundariesError, match="Level 1 is not inside Level 2"):
        user_boundaries.load(_write(tmp_path / "b.toml", text))


def test_verdict_with_a_boundaries_file(tmp_path):
    path = _write(tmp_path / "bw.toml", USER)
    proc = _bench(["verdict", "--zeta", 0.61, "--omega", 1.02, "--tau", 0.047, "--n-alpha",
                   2.773, "--inv-t-theta2", 0.444, "--category", "C", "--class", "IV",
                   "--boundaries", path, "--json", "-"], [], tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    bw = doc["levels"]["bandwidth"]
    assert bw["source"] == "TEST BOUNDARIES, not a standard: tests/test_criteria.py"
    assert bw["level"] in (1, 2) and bw["in_overall"] is False
    assert doc["criteria"] == {"damping": 1, "cap": 1, "time_delay": 1}


# --- a criterion plugin outside the package -----------------------------------------------------
PLUGIN = '''
"""A criterion plugin for the tests: Level 3 when tau_s exceeds 0.03 s (made up)."""

from bench.score.criteria import CriterionResult


class Quick:
    name, axis = "demo_quick", "pitch"
    source = "TEST CRITERION, not a standard: tests/test_criteria.py PLUGIN"

    def judge(self, inputs, condition):
        tau = inputs.get("tau_s")
        if tau is None:
            return None
        level = 1 if tau <= 0.03 else 3
        return CriterionResult(self.name, level, self.source, margin=abs(0.03 - tau),
                               margin_input="tau_s", margin_unit="s")


QUICK = Quick()
'''


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("site")
    (folder / "loes_demo_criterion.py").write_text(PLUGIN)
    info = folder / "loes_demo_criterion-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: loes-demo-criterion\n"
                                   "Version: 1.0\n")
    (info / "entry_points.txt").write_text("[loes_bench.criteria]\n"
                                           "demo_quick = loes_demo_criterion:QUICK\n")
    return folder


def test_plugin_criterion_in_verdict_and_identify(site, tmp_path):
    proc = _bench(["verdict", "--zeta", 0.7, "--omega", 2.0, "--tau", 0.05, "--n-alpha", 4,
                   "--category", "A", "--json", "-"], [site], tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["levels"]["demo_quick"]["level"] == 3
    assert doc["levels"]["demo_quick"]["source"].startswith("TEST CRITERION")
    assert any(c.startswith("demo_quick says Level 3") for c in doc["conflicts"])
    proc = _bench(["identify", _record_csv(tmp_path / "rec.csv"), "--time", "t", "--input", "u",
                   "--output", "q", "--category", "A", "--n-alpha", 4.0, "--json", "-"],
                  [site], tmp_path)
    assert proc.returncode == 0, proc.stderr
    v = json.loads(proc.stdout)["verdict"]
    assert v["levels"]["demo_quick"]["level"] == 3  # the record's LOES has tau 0.08 s
    assert v["levels"]["cap"]["source"].endswith("3.2.2.1.1, Figure 1")


@pytest.mark.slow
def test_plugin_criterion_and_user_boundaries_in_a_study_report(site, tmp_path):
    _write(tmp_path / "bw.toml", USER)
    scenario = _write(tmp_path / "s.toml", f"""schema_version = 1
name = "crit-study"
seed = 1
seeds = 2
[plant]
model = "{ROOT / 'models' / 'f14.toml'}"
[input]
kind = "3211"
[noise]
level = 0.05
[verdict]
boundaries = "bw.toml"
""")
    proc = _bench(["run", scenario, "--out", tmp_path / "out", "--workers", "1"], [site],
                  tmp_path)
    assert proc.returncode == 0, proc.stderr
    case = json.loads((tmp_path / "out" / "fq.json").read_text())["cases"][0]
    assert case["truth"]["levels"]["demo_quick"]["level"] == 3  # the truth's tau 0.047 s
    plant = case["pitch_criteria"]["plant"]
    # the plant's grid reaches 2 omega_180, so tau_p is formed
    assert plant["grid_rad_s"][1] >= 2 * plant["omega_180_rad_s"]
    assert plant["tau_p_s"] is not None
    bw = case["plant_levels"]["bandwidth"]
    assert bw["source"].startswith("TEST BOUNDARIES") and bw["level"] == 2  # omega_BW 1.3
    lines = case["verdict_lines"]
    assert any(line.startswith("the plant's bandwidth says Level 2") for line in lines)
    assert any("n_alpha_g_per_rad = 2.773" in line and "+- 0.01" in line for line in lines)
    html = (tmp_path / "out" / "report.html").read_text()
    assert "demo_quick says Level 3" in html and "bandwidth says Level 2" in html
    bad = _write(tmp_path / "bad.toml", BAD)
    scenario.write_text(scenario.read_text().replace('"bw.toml"', f'"{bad.name}"'))
    proc = _bench(["validate", scenario], [site], tmp_path)
    assert proc.returncode == 2 and "verdict.boundaries:" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 5


def _record_csv(path: Path) -> Path:
    """A noise-free 3-2-1-1 record of the LOES (s + 0.5) / (s^2 + 1.4 s + 1) e^(-0.08 s)."""
    from bench import plants
    from bench.inputs import make_input

    plant = plants.build({"kind": "tf", "num": [1.0, 0.5], "den": [1.0, 1.4, 1.0],
                          "delay_s": 0.08}, ROOT, 32.0)
    t = np.arange(960) / 32.0
    sim = plant.simulate(t, make_input("3211", t, pulse_s=1.0, start_s=1.0))
    y = np.ravel(sim.outputs)
    u = np.ravel(sim.inputs)
    rows = "\n".join(f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, u, y, strict=True))
    path.write_text("t,u,q\n" + rows + "\n")
    return path


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _bench(args, path: list[Path], cwd: Path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(p) for p in path),
           "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_an_installed_criterion_without_a_source_stops_the_verdict_in_one_line(tmp_path):
    folder = tmp_path / "site"
    folder.mkdir()
    (folder / "loes_nosource.py").write_text(PLUGIN.replace(
        'source = "TEST CRITERION, not a standard: tests/test_criteria.py PLUGIN"',
        'source = ""'))
    info = folder / "loes_nosource-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: loes-nosource\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[loes_bench.criteria]\n"
                                           "demo_quick = loes_nosource:QUICK\n")
    proc = _bench(["verdict", "--zeta", 0.7, "--omega", 2.0, "--tau", 0.05, "--n-alpha", 4,
                   "--category", "A"], [folder], tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "criterion 'demo_quick': source must name" in lines[0]
