"""Real records, real conventions (issue 23): declared sign conventions, accelerometers in g
with their sign, units checked against the form, airspeed from a column, and records that do not
end at rest; the Twin Otter flight record against SIDPAC's own figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main
from bench.records.conventions import (
    accel_to_nz,
    input_sign_warning,
    low_frequency_phase_deg,
    station_correction,
)
from bench.rest import REST_LIMIT, end_of_record, rest_warning

ROOT = Path(__file__).resolve().parent.parent
TWIN_OTTER = ROOT.parent / "shared" / "data" / "twin_otter_flight017.csv"
# SIDPAC's demo settings on this record (the data's README): 2 pi [0.3 : 0.01 : 1.3] rad/s
SIDPAC_BAND = [f"{2 * math.pi * 0.3:.9g}", f"{2 * math.pi * 1.3:.9g}"]
SIDPAC_POINTS = "101"
# SIDPAC loest on flight 017 (the data's README): value, standard error
LOEST = {"b1": (-12.603, 0.17), "b0": (-20.431, 0.97), "a1": (4.9827, 0.043),
         "a0": (15.239, 0.30)}
G0 = 9.80665


def twin_otter() -> Path:
    if not TWIN_OTTER.exists():
        pytest.skip(f"reference data {TWIN_OTTER} not present (../shared is only beside the "
                    "project's own checkout and in CI)")
    return TWIN_OTTER


def _identify(capsys, *args) -> dict:
    assert main(["identify", str(twin_otter()), "--time", "time_s", "--input",
                 "elevator_deg", "--band", *SIDPAC_BAND, "--points", SIDPAC_POINTS,
                 "--remove-offset", "initial", *args, "--json", "-"]) == 0
    out = capsys.readouterr()
    return json.loads(out.out)


def test_twin_otter_q_form_agrees_with_sidpac_loest(capsys):
    doc = _identify(capsys, "--output", "q_deg_s")
    for key, (value, se) in LOEST.items():
        ours, our_se = doc["estimate"][key], doc["std_error"][key]
        assert abs(ours - value) <= 2 * max(our_se, se), (key, ours, our_se, value, se)
    # the elevator is trailing edge down positive (nose down): said, with the fix
    conv = doc["conventions"]
    assert conv["input_scale"] == 1.0 and conv["nose_down_positive_suspected"]
    assert any("looks nose-down positive" in w and "--input-scale -1" in w
               for w in doc["warnings"])
    # a 6 s record stopped mid-response: the rest check says so
    assert doc["rest_at_end"]["at_rest"] is False
    assert any(w.startswith("the record does not end at rest") for w in doc["warnings"])


def test_twin_otter_q_nz_gives_n_alpha_in_g_per_rad(capsys):
    doc = _identify(capsys, "--input-scale", "-1", "--output", "q_deg_s", "--output", "az_g",
                    "--output-unit", "deg/s", "--output-unit", "g", "--accel-axis", "az",
                    "--form", "q+nz", "--airspeed-column", "airspeed_m_s", "--nz", "az_g",
                    "--alpha", "alpha_deg", "--alpha-unit", "deg")
    ties = doc["n_alpha_ties"]
    n_alpha, se = ties["form_k_n_over_b1"], ties["form_k_n_over_b1_std_error"]
    assert ties["form_unit"] == "g/rad" and n_alpha > 0 and 0 < se < 0.1 * n_alpha
    assert not doc["conventions"]["nose_down_positive_suspected"]
    # V/g x 1/T_theta2 with SIDPAC loest's 1/T_theta2 (b0/b1) and the record's mean airspeed
    v = doc["conventions"]["airspeed_m_s"]
    assert 72.0 < v < 74.5
    sidpac_tie = v / G0 * LOEST["b0"][0] / LOEST["b1"][0]
    regression = ties["record_slope_g_per_rad"]
    for other in (sidpac_tie, regression):
        assert abs(n_alpha - other) <= 0.30 * other, (n_alpha, other)


def test_twin_otter_nz_form_takes_the_accelerometer_sign(capsys):
    up = _identify(capsys, "--input-scale", "-1", "--output", "az_g", "--output-unit", "g",
                   "--accel-axis", "az", "--form", "nz")
    down = _identify(capsys, "--input-scale", "-1", "--output", "az_g", "--output-unit", "g",
                     "--form", "nz")
    assert up["estimate"]["k_n"] > 0  # a pull gives positive load factor
    assert down["estimate"]["k_n"] == pytest.approx(-up["estimate"]["k_n"], rel=1e-6)


@pytest.mark.parametrize("args, rule", [
    (["--output", "q_deg_s", "--output-unit", "deg"],
     "--output 'q_deg_s': its unit is an angle (rad), but the form's output 'q' is a rate"),
    (["--output", "q_deg_s", "--output-unit", "g"],
     "--output 'q_deg_s': its unit is an acceleration (g), but the form's output 'q' is a rate"),
    (["--output", "q_deg_s", "--output", "az_g", "--form", "q+nz", "--output-unit", "deg/s",
      "--output-unit", "deg/s"],
     "--output 'az_g': its unit is a rate (rad/s), but the form's output 'nz' is an "
     "acceleration"),
    (["--output", "q_deg_s", "--output-unit", "deg/s", "--output-unit", "g"],
     "--output-unit: given 2 times for 1 output(s)"),
    (["--output", "q_deg_s", "--accel-station", "1.5"], "--accel-station: corrects an "
                                                        "accelerometer output"),
    (["--output", "q_deg_s", "--accel-station", "nan"], "--accel-station: must be a finite"),
    (["--output", "q_deg_s", "--airspeed-column", "speed"], "speed"),
])
def test_bad_conventions_are_one_line_exit_2(args, rule, capsys):
    path = twin_otter()
    code = main(["identify", str(path), "--time", "time_s", "--input", "elevator_deg", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and rule in err[0] and "Traceback" not in err[0]


def test_bad_accel_axis_is_refused_by_its_choices(capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["identify", str(tmp_path / "x.csv"), "--input", "u", "--output", "y",
              "--accel-axis", "down"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--accel-axis: invalid choice: 'down'" in err[0]


def test_an_hdf5_units_attribute_is_not_overridden(tmp_path, capsys):
    h5py = pytest.importorskip("h5py")
    t = np.arange(400) / 50.0
    u = np.where((t > 1) & (t < 2), 1.0, 0.0)
    y = np.convolve(u, np.exp(-t) / 50.0)[: t.size]
    path = tmp_path / "rec.h5"
    with h5py.File(path, "w") as f:
        f["t"] = t
        f["u"] = u
        f["q"] = np.degrees(y)
        f["q"].attrs["units"] = "deg/s"
    base = ["identify", str(path), "--time", "t", "--input", "u", "--output", "q",
            "--band", "0.5", "10", "--allow-failed", "--json", "-"]
    assert main([*base, "--output-unit", "rad/s"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--output-unit rad/s" in err[0] and "'deg/s'" in err[0]
    assert main([*base, "--output-unit", "deg/s"]) == 0  # the same unit, said twice, is fine
    doc = json.loads(capsys.readouterr().out)
    assert doc["conventions"]["output_units"] == ["rad/s"]


def test_accelerometer_conventions():
    az = np.array([-1.0, -1.2, -0.9])
    assert np.array_equal(accel_to_nz(az, "az"), -az)
    assert np.array_equal(accel_to_nz(az, "nz"), az)
    # a sensor 2 m ahead of the c.g. under a steady pitch acceleration of 0.5 rad/s^2 reads
    # 2 x 0.5 / g more than the c.g.
    dt = 0.02
    q = 0.5 * np.arange(50) * dt
    nz_sensor = 1.0 + 2.0 * 0.5 / 9.80665 * np.ones(50)
    assert np.allclose(station_correction(nz_sensor, q, dt, 2.0), 1.0)


def test_low_frequency_phase_says_the_sign():
    t = np.arange(2000) / 50.0
    u = np.sin(0.8 * t) + np.sin(2.3 * t)
    y = 0.5 * u  # a static gain: phase 0
    assert abs(low_frequency_phase_deg(t, u, y, [0.5, 5.0])) < 1.0
    assert abs(abs(low_frequency_phase_deg(t, u, -y, [0.5, 5.0])) - 180.0) < 1.0
    assert input_sign_warning(0.0, 1.0) is None
    assert "--input-scale -1" in input_sign_warning(175.0, 1.0)


def test_rest_at_end_measures_value_and_slope():
    t = np.arange(0, 30, 1 / 32)
    settled = np.exp(-t) * np.sin(3 * t)
    doc = end_of_record(t, settled, 0.1)
    assert doc["at_rest"] and doc["end_value_fraction"] < 1e-6
    assert rest_warning(doc, 0.1) is None
    ramp = np.exp(-t) * np.sin(3 * t) + 0.02 * t / 30
    doc = end_of_record(t, ramp, 0.1)
    assert not doc["at_rest"] and doc["end_value_fraction"] > REST_LIMIT
    assert doc["leakage_at_band_low"] > 0
    line = rest_warning(doc, 0.1)
    assert line and "\n" not in line and "expected leakage" in line
