"""Defects a new user met (issue 27), each pinned by a test that failed before its fix."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "examples" / "f16_3211.csv"
COLS = ["--time", "time_s", "--input", "stick", "--output", "q_deg_s", "--output-unit",
        "deg/s", "--hold", "zoh"]


# --- verdict --airspeed with --inv-t-theta2 -------------------------------------------------
def test_verdict_takes_n_alpha_from_airspeed_and_inv_t_theta2(capsys):
    args = ["verdict", "--zeta", "0.6", "--omega", "1.0", "--tau", "0.06", "--category", "C",
            "--class", "IV", "--json", "-"]
    assert main([*args, "--airspeed", "61.25", "--inv-t-theta2", "0.5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # V / (g T_theta2) = 61.25 * 0.5 / 9.80665 (bench.score.n_alpha)
    assert doc["inputs"]["n_alpha_g_per_rad"] == pytest.approx(61.25 * 0.5 / 9.80665, rel=1e-12)
    assert doc["pitch_criteria"]["loes_dropback"].get("reason") is None  # 1/T_theta2 used
    assert main([*args, "--airspeed", "61.25"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "--inv-t-theta2" in err


# --- non-q forms: what the console says ----------------------------------------------------
def _roll_csv(tmp_path) -> Path:
    """A roll-rate record of p/Fas = 2.6 e^(-0.1 s) / (s + 2) (the p form's LOES) through a
    doublet, 32 Hz, simulated exactly for the held input by the bench's tf plant."""
    from bench.plants.tf import TfPlant

    plant = TfPlant(num=[2.6], den=[1.0, 2.0], delay_s=0.1)
    t = np.arange(0, 20, 1 / 32)
    u = np.where((t >= 1) & (t < 2), 1.0, 0.0) - np.where((t >= 2) & (t < 3), 1.0, 0.0)
    y = plant.simulate(t, u).outputs
    y = y + 0.01 * np.std(y) * np.random.default_rng(0).standard_normal(t.size)
    path = tmp_path / "roll.csv"
    rows = (f"{a:.17g},{b:.17g},{c:.17g}\n" for a, b, c in zip(t, u, y, strict=True))
    path.write_text("t,ail,p\n" + "".join(rows))
    return path


def test_non_q_form_console_names_only_what_it_shows(tmp_path, capsys):
    path = _roll_csv(tmp_path)
    base = ["identify", str(path), "--time", "t", "--input", "ail", "--output", "p",
            "--form", "p", "--hold", "zoh"]
    assert main(base) == 0
    out = capsys.readouterr().out
    if "white" not in out.split("tau_p_s", 1)[1].splitlines()[0]:
        assert "figure beside" not in out  # no second figure is shown, so none is announced
    assert "fit quality: none for the form p" in out
    # the true delay 0.1 s is beyond the bound: the fit sits on it, which the bench's acceptance
    # rule refuses (on_bound: exit 1), and the console says both
    assert main([*base, "--tau-max", "0.05"]) == 1
    out = capsys.readouterr().out
    assert "warning: tau_p_s 0.05 s is on its bound [0, 0.05]" in out
    assert "refused by the bench: on_bound" in out


# --- time-oe honours --tau-max -------------------------------------------------------------
def test_time_oe_keeps_the_delay_within_tau_max(capsys):
    assert main(["identify", str(CSV), *COLS, "--method", "time-oe", "--json", "-"]) == 0
    free = json.loads(capsys.readouterr().out)["estimate"]["tau_s"]
    bound = round(free / 2, 4)
    assert bound > 0
    # held at the bound, which the bench's acceptance rule refuses (on_bound: exit 1)
    assert main(["identify", str(CSV), *COLS, "--method", "time-oe", "--tau-max", str(bound),
                 "--json", "-"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["estimate"]["tau_s"] <= bound + 1e-12 and doc["refusal"] == "on_bound"
    assert main(["identify", str(CSV), *COLS, "--method", "time-oe", "--tau-max",
                 str(bound)]) == 1
    assert f"warning: tau_s {bound:g} s is on its bound" in capsys.readouterr().out


# --- a corrupt .mat file --------------------------------------------------------------------
def test_corrupt_or_truncated_mat_file_is_one_line_exit_2(tmp_path, capsys):
    import scipy.io

    t = np.arange(200) / 32
    good = tmp_path / "good.mat"
    scipy.io.savemat(good, {"t": t, "u": np.sin(t), "q": np.cos(t)})
    data = good.read_bytes()
    cases = {"header.mat": b"MATLAB 5.0 MAT-file, garbage",
             **{f"cut{n}.mat": data[:n] for n in (10, 100, 140, len(data) // 2, len(data) - 10)}}
    for name, content in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        assert main(["identify", str(path), "--time", "t", "--input", "u", "--output",
                     "q"]) == 2, name
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (name, err)
        assert str(path) in err


# --- noise.level has an upper limit ---------------------------------------------------------
@pytest.mark.parametrize("table", ["[noise]\nlevel = 10\n", "[noise.input]\nlevel = 2.0\n",
                                   "[noise]\ninput_level = 1.5\n"])
def test_noise_level_above_one_is_refused(tmp_path, capsys, table):
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text()
    text = text.replace('"noise.level" = [0.0, 0.1, 0.2, 0.3]\n', "")
    text = re.sub(r"\[noise\]\nlevel = [^\n]*\n", "", text) + table
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "models").symlink_to(ROOT / "models")
    path = tmp_path / "scenarios" / "s.toml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "from 0 to 1.0" in err and len(err.strip().splitlines()) == 1


# --- NaN and gaps outside the window; a gap named a gap -------------------------------------
def _edited_csv(tmp_path, name, edit) -> Path:
    lines = CSV.read_text().splitlines()
    rows = edit(lines[1:])
    path = tmp_path / name
    path.write_text("\n".join([lines[0], *rows]) + "\n")
    return path


def _nan_at(rows, k):
    cells = rows[k].split(",")
    cells[2] = "nan"
    return [*rows[:k], ",".join(cells), *rows[k + 1:]]


def test_nan_or_gap_outside_the_window_is_no_error_and_inside_it_is(tmp_path, capsys):
    nan = _edited_csv(tmp_path, "nan.csv", lambda r: _nan_at(r, 900))  # t = 28.125 s
    gap = _edited_csv(tmp_path, "gap.csv", lambda r: r[:850] + r[871:])  # 26.53..27.22 s
    window = ["--window", "1", "20", "--json", "-"]
    assert main(["identify", str(CSV), *COLS, *window]) == 0
    clean = json.loads(capsys.readouterr().out)["estimate"]
    for path in (nan, gap):
        assert main(["identify", str(path), *COLS, *window]) == 0, path
        assert json.loads(capsys.readouterr().out)["estimate"] == clean  # the same samples
    assert main(["identify", str(nan), *COLS]) == 2
    err = capsys.readouterr().err
    assert "NaN or inf at t = 28.125 s" in err and "--window" in err
    assert main(["identify", str(gap), *COLS]) == 2
    err = capsys.readouterr().err
    assert "a gap of 0.6875 s from t = 26.5312 s" in err and "non-uniform" not in err


# --- --window auto says which window it chose -------------------------------------------------
def test_window_auto_prints_the_window_it_chose(tmp_path, capsys):
    lines = CSV.read_text().splitlines()
    rest = [f"{30 + k / 32!r},0.0,0.0" for k in range(640)]  # 20 s more of trimmed flight
    path = tmp_path / "long.csv"
    path.write_text("\n".join([*lines, *rest]) + "\n")
    assert main(["identify", str(path), *COLS, "--window", "auto"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"Window: (\S+) to (\S+) s of the file's clock \((.*)\)", out)
    assert m, out[:2000]
    assert float(m.group(1)) >= 0 and float(m.group(2)) < 50 and "segment 1 of 1" in m.group(3)
    assert out.index("Window:") < out.index("method czt-eem-oem")


# --- run: done in the command's wall time ---------------------------------------------------
@pytest.mark.slow
def test_run_reports_the_commands_own_wall_time(tmp_path, capsys):
    import time

    started = time.perf_counter()
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "2",
                 "--workers", "1", "--out", str(tmp_path / "s")]) == 0
    total = time.perf_counter() - started
    said = float(re.search(r"done in (\S+) s", capsys.readouterr().err).group(1))
    assert abs(said - total) <= 0.05 * total + 0.5, (said, total)


# --- perf: the machine as it is --------------------------------------------------------------
def test_perf_describes_the_machine_it_ran_on():
    import os

    from bench.tools import perf

    m = perf.machine()
    assert m["cores"] == os.cpu_count()
    text = perf.machine_text(m)
    assert f"Machine: {os.cpu_count()} cores" in text and "shared and noisy" not in text
    quiet = perf.machine_text({**m, "cores": 64, "load_average_1_5_15_min": [0.1, 0.1, 0.1]})
    assert "64 cores" in quiet and "quiet" in quiet


# --- the documentation's F-16 numbers agree with the code ------------------------------------
@pytest.mark.slow
def test_docs_state_the_f16_n_alpha_and_true_airspeed_the_plant_has():
    import tomllib

    from bench import plants
    from bench.score.n_alpha import flight_condition_doc
    from tests.docs_examples import all_examples, doc_files

    table = tomllib.loads((ROOT / "models" / "f16.toml").read_text())
    fc = flight_condition_doc(plants.build(table, ROOT / "models", 32.0))
    text = "\n".join(p.read_text() for p in doc_files())
    assert f"{fc['n_alpha_g_per_rad']:.2f} g/rad" in text  # 16.05, the plant's steady state
    assert "13.2 g/rad for the F-16" not in text
    speeds = [float(ex.words[ex.words.index("--airspeed") + 1]) for ex in all_examples()
              if "examples/f16_3211.csv" in ex.words and "--airspeed" in ex.words]
    assert speeds and all(abs(v - fc["airspeed_m_s"]) < 0.1 for v in speeds)  # true airspeed


# --- tune: where the rest of the table is; a row without a prediction is infeasible ----------
@pytest.mark.slow
def test_tune_names_where_the_rest_is_and_refuses_rows_without_a_prediction(tmp_path, capsys,
                                                                           monkeypatch):
    from bench.design import tune

    real = tune.predict

    def predict(case, base_dir, prep=None):  # the noise-free fit of the 4 s pulse: no finite
        pred = real(case, base_dir, prep)      # bias, as when a fit fails
        if case.input["pulse_s"] == 4.0:
            pred.bias["zeta"] = float("nan")
        return pred

    monkeypatch.setattr(tune, "predict", predict)
    out = tmp_path / "tune"
    assert main(["tune", str(ROOT / "scenarios" / "f14_3211.toml"), "--vary",
                 "input.pulse_s=0.25:4.0:0.25", "--mc-seeds", "0", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"... 1 more in {out / 'tune.md'}" in text and "JSON document" not in text
    md = (out / "tune.md").read_text()
    rows = [ln for ln in md.splitlines() if re.match(r"\| \d+ \|", ln)]
    assert len(rows) == 16  # every candidate in tune.md
    row = next(r for r in rows if r.split("|")[2].strip() == "4.0")
    assert "no: no predicted objective: the noise-free fit gives no finite zeta" in row
    for r in rows:  # a row without an objective is never feasible
        cells = [c.strip() for c in r.split("|")]
        if cells[5] == "-":  # the objective column
            assert cells[-2].startswith("no: "), r
