"""Lateral-directional verdict (bench.score.lateral) and the F-16's lateral channels.

The expected limits below are typed in here from MIL-F-8785C Tables VI, VII, VIII and 3.5.3 (as
the module cites them), independently of the module's own tables, so a wrong transcription in
either fails. Every boundary is tested just inside (on the limit: the better Level, limits are
inclusive) and just outside (a relative 1e-9 beyond it: the next Level).
"""

from __future__ import annotations

import json
import math

import pytest

from bench.cli import main
from bench.score.lateral import CRITERIA, lateral_verdict, limits
from bench.score.verdict import VerdictInputError

CATEGORIES = ("A", "B", "C")
CLASSES = ("I", "II-C", "II-L", "III", "IV")
EPS = 1e-9  # relative step across a limit: far below any table's resolution

# MIL-F-8785C Table VII, maximum roll-mode time constant (s), Levels 1-3
ROLL_MODE = {("A", c): (1.0, 1.4, 10.0) for c in ("I", "IV")}
ROLL_MODE |= {("A", c): (1.4, 3.0, 10.0) for c in ("II-C", "II-L", "III")}
ROLL_MODE |= {("B", c): (1.4, 3.0, 10.0) for c in CLASSES}
ROLL_MODE |= {("C", c): (1.0, 1.4, 10.0) for c in ("I", "II-C", "IV")}
ROLL_MODE |= {("C", c): (1.4, 3.0, 10.0) for c in ("II-L", "III")}
# Table VI Level 1 (min zeta_d, min zeta_d omega_d, min omega_d); Levels 2 and 3 for all
DUTCH_L1 = {("A", c): (0.19, 0.35, 1.0) for c in ("I", "IV")}
DUTCH_L1 |= {("A", c): (0.19, 0.35, 0.4) for c in ("II-C", "II-L", "III")}
DUTCH_L1 |= {("B", c): (0.08, 0.15, 0.4) for c in CLASSES}
DUTCH_L1 |= {("C", c): (0.08, 0.15, 1.0) for c in ("I", "II-C", "IV")}
DUTCH_L1 |= {("C", c): (0.08, 0.10, 0.4) for c in ("II-L", "III")}
DUTCH_L2, DUTCH_L3 = (0.02, 0.05, 0.4), (0.0, 0.0, 0.4)
# Table VIII, minimum spiral time to double amplitude (s), Levels 1-3
SPIRAL = {"A": (12.0, 8.0, 4.0), "B": (20.0, 8.0, 4.0), "C": (12.0, 8.0, 4.0)}
# 3.5.3, maximum roll time delay (s), Levels 1-3
DELAY = (0.10, 0.20, 0.25)
CASES = [(cat, cls) for cat in CATEGORIES for cls in CLASSES]


def _dutch(cat, cls):
    return {1: DUTCH_L1[(cat, cls)], 2: DUTCH_L2, 3: DUTCH_L3}


@pytest.mark.parametrize(("cat", "cls"), CASES)
def test_limits_are_the_tables(cat, cls):
    table = limits(cat, cls)
    assert set(table) == set(CRITERIA)
    assert tuple(table["roll_mode"].values()) == ROLL_MODE[(cat, cls)]
    assert tuple(table["spiral"].values()) == SPIRAL[cat]
    assert tuple(table["roll_time_delay"].values()) == DELAY
    for lv, (zeta, zeta_omega, omega) in _dutch(cat, cls).items():
        assert table["dutch_roll_damping"][lv] == zeta
        assert table["dutch_roll_zeta_omega"][lv] == zeta_omega
        assert table["dutch_roll_frequency"][lv] == omega


@pytest.mark.parametrize(("cat", "cls"), CASES)
def test_roll_mode_boundaries(cat, cls):
    for lv, t_max in enumerate(ROLL_MODE[(cat, cls)], start=1):
        assert lateral_verdict(cat, cls, t_r_s=t_max).criteria["roll_mode"] == lv
        assert lateral_verdict(cat, cls, t_r_s=t_max * (1 + EPS)).criteria["roll_mode"] == lv + 1


def test_unstable_roll_mode_is_level_4_with_reason():
    v = lateral_verdict("B", "II-L", t_r_s=-2.0)
    assert (v.level, v.criteria["roll_mode"], v.reason) == (4, 4, "unstable_roll_mode")


@pytest.mark.parametrize("cat", CATEGORIES)
def test_roll_time_delay_boundaries(cat):
    for lv, tau_max in enumerate(DELAY, start=1):
        v_in = lateral_verdict(cat, "IV", tau_p_s=tau_max)
        v_out = lateral_verdict(cat, "IV", tau_p_s=tau_max * (1 + EPS))
        assert (v_in.criteria["roll_time_delay"], v_out.criteria["roll_time_delay"]) == (lv,
                                                                                         lv + 1)


@pytest.mark.parametrize(("cat", "cls"), CASES)
def test_dutch_roll_damping_boundaries(cat, cls):
    for lv, (zeta_min, _, _) in _dutch(cat, cls).items():
        on = lateral_verdict(cat, cls, zeta_d=zeta_min, omega_d_rad_s=50.0)
        below = lateral_verdict(cat, cls, zeta_d=zeta_min - EPS * max(zeta_min, 1.0),
                                omega_d_rad_s=50.0)
        assert on.criteria["dutch_roll_damping"] == lv
        assert below.criteria["dutch_roll_damping"] == lv + 1


@pytest.mark.parametrize(("cat", "cls"), CASES)
def test_dutch_roll_frequency_boundaries(cat, cls):
    def level(omega):
        v = lateral_verdict(cat, cls, zeta_d=0.9, omega_d_rad_s=omega)
        return v.criteria["dutch_roll_frequency"]

    w1 = DUTCH_L1[(cat, cls)][2]
    assert level(w1) == 1
    assert level(w1 * (1 - EPS)) == (2 if w1 > 0.4 else 4)
    assert level(0.4) == (2 if w1 > 0.4 else 1)
    assert level(0.4 * (1 - EPS)) == 4  # Levels 2 and 3 share 0.4 rad/s


@pytest.mark.parametrize(("cat", "cls"), CASES)
def test_dutch_roll_zeta_omega_boundaries(cat, cls):
    omega = 5.0  # above every frequency minimum; zeta_d omega_d moves with zeta_d
    for lv, (_, zw_min, _) in _dutch(cat, cls).items():
        on = lateral_verdict(cat, cls, zeta_d=zw_min / omega, omega_d_rad_s=omega)
        below = lateral_verdict(cat, cls, zeta_d=(zw_min - EPS * max(zw_min, 1.0)) / omega,
                                omega_d_rad_s=omega)
        assert on.criteria["dutch_roll_zeta_omega"] == lv
        assert below.criteria["dutch_roll_zeta_omega"] == lv + 1


def test_class_iii_need_not_exceed_zeta_0_7():
    # Table VI note *: omega_d 0.45 would need zeta_d 0.35 / 0.45 = 0.78 for Level 1
    at_cap = lateral_verdict("A", "III", zeta_d=0.7, omega_d_rad_s=0.45)
    below = lateral_verdict("A", "III", zeta_d=0.7 * (1 - EPS), omega_d_rad_s=0.45)
    assert at_cap.criteria["dutch_roll_zeta_omega"] == 1
    assert below.criteria["dutch_roll_zeta_omega"] == 2
    other = lateral_verdict("A", "II-L", zeta_d=0.7, omega_d_rad_s=0.45)  # no cap: Class III
    assert other.criteria["dutch_roll_zeta_omega"] == 2


def test_combat_ground_attack_row_for_class_iv():
    on = lateral_verdict("A", "IV", zeta_d=0.4, omega_d_rad_s=3.0, combat_or_ground_attack=True)
    below = lateral_verdict("A", "IV", zeta_d=0.4 * (1 - EPS), omega_d_rad_s=3.0,
                            combat_or_ground_attack=True)
    assert (on.criteria["dutch_roll_damping"], below.criteria["dutch_roll_damping"]) == (1, 2)
    general = lateral_verdict("A", "IV", zeta_d=0.3, omega_d_rad_s=3.0)
    assert general.criteria["dutch_roll_damping"] == 1  # the general Category A row: 0.19
    class_i = lateral_verdict("A", "I", zeta_d=0.3, omega_d_rad_s=3.0,
                              combat_or_ground_attack=True)
    assert class_i.criteria["dutch_roll_damping"] == 1  # the CO/GA row is Class IV's only


def test_phi_beta_raises_the_zeta_omega_minimum():
    # omega_d^2 |phi/beta| = 4 * 10 = 40: Level 1 minimum 0.35 + 0.014 * 20 = 0.63 rad/s
    kw = {"omega_d_rad_s": 2.0, "phi_beta_ratio": 10.0}
    assert lateral_verdict("A", "IV", zeta_d=0.63 / 2, **kw).criteria[
        "dutch_roll_zeta_omega"] == 1
    below = lateral_verdict("A", "IV", zeta_d=0.63 / 2 * (1 - EPS), **kw)
    assert below.criteria["dutch_roll_zeta_omega"] == 2  # Level 2: 0.05 + 0.009 * 20 = 0.23
    assert lateral_verdict("A", "IV", zeta_d=0.23 / 2 * (1 - EPS), **kw).criteria[
        "dutch_roll_zeta_omega"] == 3
    # at omega_d^2 |phi/beta| <= 20 nothing changes
    assert limits("A", "IV", omega_d_rad_s=2.0, phi_beta_ratio=5.0) == limits("A", "IV")


@pytest.mark.parametrize("cat", CATEGORIES)
def test_spiral_boundaries(cat):
    for lv, t2_min in enumerate(SPIRAL[cat], start=1):
        assert lateral_verdict(cat, "IV", spiral_t2_s=t2_min).criteria["spiral"] == lv
        assert lateral_verdict(cat, "IV", spiral_t2_s=t2_min * (1 - EPS)).criteria[
            "spiral"] == lv + 1
    assert lateral_verdict(cat, "IV", spiral_t2_s=math.inf).criteria["spiral"] == 1


def test_overall_level_is_the_worst_judged_criterion():
    v = lateral_verdict("A", "IV", t_r_s=0.5, tau_p_s=0.15, zeta_d=0.3, omega_d_rad_s=3.0,
                        spiral_t2_s=5.0)
    assert dict(v.criteria) == {"roll_mode": 1, "roll_time_delay": 2, "dutch_roll_damping": 1,
                                "dutch_roll_frequency": 1, "dutch_roll_zeta_omega": 1,
                                "spiral": 3}
    assert v.level == 3
    assert set(lateral_verdict("A", "IV", t_r_s=0.5).criteria) == {"roll_mode"}


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"aircraft_class": None}, "class must be given"),
    ({"aircraft_class": "II"}, "class must be one of"),
    ({"category": None}, "category must be given"),
    ({"category": "D"}, "category must be one of"),
    ({"t_r_s": None}, "at least one of"),
    ({"zeta_d": 0.3}, "omega_d_rad_s must be given with zeta_d"),
    ({"t_r_s": math.nan}, "t_r_s must be finite"),
    ({"tau_p_s": -0.1}, "tau_p_s must be finite and >= 0"),
    ({"spiral_t2_s": 0.0}, "spiral_t2_s must be finite and > 0"),
])
def test_bad_input_names_the_argument(kwargs, message):
    args = {"category": "A", "aircraft_class": "IV", "t_r_s": 0.5, **kwargs}
    with pytest.raises(VerdictInputError, match=message):
        lateral_verdict(args.pop("category"), args.pop("aircraft_class"), **args)


def test_cli_lateral_verdict_json(capsys):
    assert main(["verdict", "--axis", "lateral", "--category", "A", "--class", "IV",
                 "--t-r", "1.2", "--zeta-d", "0.3", "--omega-d", "3", "--spiral-t2", "inf",
                 "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["axis"] == "lateral" and doc["level"] == 2
    assert doc["criteria"]["roll_mode"] == 2 and doc["inputs"]["spiral_t2_s"] is None


def _exit_code(argv) -> int:
    """main's return code, or argparse's exit code for a bad option value."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(("argv", "message"), [
    (["--t-r", "1"], "--class must be given for a lateral verdict"),
    (["--class", "IV"], "--axis lateral: give at least one of"),
    (["--class", "IV", "--zeta-d", "0.3"], "--omega-d must be given with --zeta-d"),
    (["--class", "IV", "--t-r", "1", "--zeta", "0.5"], "--zeta: pitch-axis option"),
    (["--class", "V", "--t-r", "1"], "invalid choice"),
])
def test_cli_lateral_bad_usage_is_one_line_exit_2(capsys, argv, message):
    assert _exit_code(["verdict", "--axis", "lateral", "--category", "A", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_cli_lateral_category_required(capsys):
    assert _exit_code(["verdict", "--axis", "lateral", "--class", "IV", "--t-r", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--category" in err and len(err.splitlines()) == 1


def test_cli_pitch_rejects_lateral_options(capsys):
    assert main(["verdict", "--category", "A", "--zeta", "0.5", "--omega", "2", "--tau", "0.05",
                 "--n-alpha", "20", "--t-r", "1"]) == 2
    assert "--t-r: lateral-axis option" in capsys.readouterr().err


def test_cli_lateral_from_estimate(tmp_path, capsys):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"schema_version": 1, "estimate": {
        "l_p": 2.6, "t_r_s": 0.45, "tau_p_s": 0.12}}))
    assert main(["verdict", "--axis", "lateral", "--estimate", str(path), "--category", "A",
                 "--class", "IV", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["criteria"] == {"roll_mode": 1, "roll_time_delay": 2}
    pitch = tmp_path / "q.json"
    pitch.write_text(json.dumps({"estimate": {"zeta": 0.5, "omega_rad_s": 2.0}}))
    assert main(["verdict", "--axis", "lateral", "--estimate", str(pitch), "--category", "A",
                 "--class", "IV"]) == 2
    assert "holds none of t_r_s" in capsys.readouterr().err


# --- JSBSim F-16 lateral-directional axis (models/f16_lateral.toml) ---------------------------
F16_LATERAL = {"kind": "jsbsim", "model": "models/f16_lateral.toml"}
F16_RUDDER = {**F16_LATERAL, "input_property": "fcs/rudder-cmd-norm",
              "output_property": "aero/beta-rad", "elevator_property": "fcs/rudder-pos-norm"}


def _pulse(rate_hz=32.0, seconds=10.0, amplitude=0.01):
    import numpy as np

    time_s = np.arange(round(seconds * rate_hz) + 1) / rate_hz
    return time_s, np.where((time_s >= 1.0) & (time_s < 2.0), amplitude, 0.0)


def test_f16_aileron_rolls_right_and_p_is_the_output(cache_dir):
    import numpy as np

    from bench.plants.jsbsim import build
    from tests.conftest import ROOT

    plant = build(F16_LATERAL, ROOT, 32.0)
    info = plant.describe()
    assert (info["altitude_ft"], info["airspeed_kcas"]) == (20000.0, 300.0)  # f16.toml's
    assert info["elevator_rate_limit_per_s"] == pytest.approx(2.0 / 0.3)  # aileron kinematic
    sim = plant.simulate(*_pulse())
    np.testing.assert_array_equal(sim.outputs, sim.channels["p_rad_s"] - sim.info["trim_output"])
    assert sim.outputs.max() > 0.0 and sim.outputs.max() > 10 * -sim.outputs.min()
    assert sim.channels["phi_rad"].max() > 0.0  # banked right
    assert 0.0 < sim.info["beta_peak_excursion_deg"] < 1.0  # a small-signal manoeuvre
    assert sim.info["rate_limit_fraction"] == 0.0


def test_f16_rudder_gives_positive_sideslip(cache_dir):
    from bench.plants.jsbsim import build
    from tests.conftest import ROOT

    plant = build(F16_RUDDER, ROOT, 32.0)
    assert plant.describe()["elevator_rate_limit_per_s"] == pytest.approx(2.0 / 0.4)
    sim = plant.simulate(*_pulse())
    k = round(1.5 * 32)  # half-way through the pulse
    assert sim.outputs[k] > 0.0 and sim.channels["r_rad_s"][k] < 0.0  # nose left, wind from right


@pytest.mark.slow
def test_f16_lateral_frequency_response_is_small_signal(cache_dir):
    import numpy as np

    from bench.plants.jsbsim import build
    from tests.conftest import ROOT

    plant = build(F16_LATERAL, ROOT, 32.0)
    response = plant.frequency_response(np.array([0.3, 1.0, 3.0]))
    assert plant.linearity_deviation < 0.01  # measured 9e-4 (fr_amplitude 2e-4 and 1e-4)
    assert np.all(response.real > 0.0)  # roll rate follows the stick below the roll mode


def test_f16_lateral_pair_outputs_p_and_beta(cache_dir):
    import numpy as np

    from bench import plants
    from tests.conftest import ROOT

    table = {**F16_LATERAL, "outputs": ["p", "beta"]}
    assert plants.validate(table, "s.toml", ROOT) == []
    plant = plants.build(table, ROOT, 32.0)
    sim = plant.simulate(*_pulse())
    assert sim.outputs.shape[1] == 2
    np.testing.assert_array_equal(sim.outputs[:, 0],
                                  sim.channels["p_rad_s"] - sim.info["trim_output"])
    assert np.abs(sim.outputs[:, 1]).max() > 0.0  # the aileron's sideslip
    bad = plants.validate({**F16_LATERAL, "outputs": ["p", "sideslip"]}, "s.toml", ROOT)
    assert len(bad) == 1 and "'sideslip' is not an output" in bad[0]

