"""The command line: documents, exit codes, and one clear line for every bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from bench.cli import main
from tests.conftest import ROOT, sidpac_csv

SIDPAC_TRUE = {"b1": 0.4, "b0": 0.1, "a1": 0.9, "a0": 2.0, "tau_s": 0.2}


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _write_csv(path, columns: dict):
    names = list(columns)
    rows = zip(*(columns[n] for n in names), strict=True)
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(str(v) for v in r)
                                                       for r in rows) + "\n")
    return path


def test_identify_sidpac_q_true_recovers_true_loes(capsys):
    csv_path = sidpac_csv()
    code, out, err = _cli(capsys, "identify", csv_path, "--time", "time_s", "--input", "stick",
                          "--output", "q_true", "--band", 0.126, 6.28, "--points", 50,
                          "--json", "-")
    assert code == 0, err
    doc = json.loads(out)  # exactly one JSON document on stdout
    assert doc["converged"] and doc["method"] == "czt-eem-oem"
    for key, value in SIDPAC_TRUE.items():  # ../shared/data/README.md: to 1 %
        assert doc["estimate"][key] == pytest.approx(value, rel=0.01), key


def test_identify_sidpac_q_measured_matches_sidpac_fdoe(capsys):
    # a peer check against SIDPAC's own fdoe output-error numbers (../shared/data/README.md)
    csv_path = sidpac_csv()
    code, out, _ = _cli(capsys, "identify", csv_path, "--time", "time_s", "--input", "stick",
                        "--output", "q_measured", "--band", 0.126, 6.28, "--points", 50,
                        "--json", "-")
    sidpac = {"b1": 0.330, "b0": 0.107, "a1": 0.843, "a0": 1.929, "tau_s": 0.198}
    est = json.loads(out)["estimate"]
    for key, value in sidpac.items():
        assert est[key] == pytest.approx(value, rel=0.01, abs=1.5e-3), key


@pytest.fixture
def good_columns():
    t = np.arange(400) / 32.0
    u = np.sin(0.5 * t) * (t < 10)
    return {"t": t, "u": u, "y": np.cumsum(u) / 32}


@pytest.mark.parametrize("mutate,expected", [
    (lambda c: c.pop("y"), "--output 'y': no such column"),
    (lambda c: c["y"].__setitem__(5, np.nan), "--output 'y': NaN or inf at t = 0.15625 s"),
    (lambda c: c["t"].__setitem__(slice(200, None), c["t"][200:] + 0.01),
     "column 't': non-uniform sampling"),
    (lambda c: c.update({k: v[:20] for k, v in c.items()}), "20 samples; at least 64"),
    (lambda c: c.update(u=np.zeros_like(c["u"])), "column 'u': the input is constant"),
])
def test_identify_bad_csv(tmp_path, capsys, good_columns, mutate, expected):
    mutate(good_columns)
    path = _write_csv(tmp_path / "rec.csv", good_columns)
    code, out, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u", "--output", "y")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and str(path) in lines[0], err


def test_identify_bad_band(tmp_path, capsys, good_columns):
    path = _write_csv(tmp_path / "rec.csv", good_columns)
    code, _, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u", "--output", "y",
                        "--band", 1, 200)
    assert code == 2 and "below the Nyquist frequency" in err
    code, _, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u", "--output", "y",
                        "--band", 5, 1)
    assert code == 2 and "increasing and positive" in err


def test_identify_missing_file(capsys, tmp_path):
    code, _, err = _cli(capsys, "identify", tmp_path / "nope.csv", "--time", "t", "--input", "u",
                        "--output", "y")
    assert code == 2 and "nope.csv: no such file" in err


def test_validate(capsys, tmp_path):
    code, out, _ = _cli(capsys, "validate", *sorted((ROOT / "scenarios").rglob("*.toml")))
    assert code == 0 and "table2.toml: ok (28 cases x 100 seeds)" in out
    bad = tmp_path / "bad.toml"
    bad.write_text('schema_version = 1\nname = "b"\n[plant]\nkind = "tf"\nnum = [1.0]\n'
                   'den = [1.0, 1.0]\n[input]\nkind = "dublet"\n')
    code, _, err = _cli(capsys, "validate", bad)
    assert code == 2
    assert f"{bad}: input.kind: must be one of 3211, doublet, pulse, step, sweep" in err
    assert "got 'dublet' (did you mean 'doublet'?)" in err


def test_run_json_stdout_is_one_document(capsys, tmp_path):
    t0 = time.perf_counter()
    code, out, err = _cli(capsys, "run", ROOT / "scenarios" / "f14_3211.toml", "--seeds", 2,
                          "--out", tmp_path, "--json", "-")
    outer = time.perf_counter() - t0
    assert code == 0, err
    # "done in": the command's wall time split by phase (the progress lines show on a
    # terminal only: tests/test_progress.py)
    done = re.search(r"done in ([\d.]+) s \(setup ([\d.]+) s, truth ([\d.]+) s, "
                     r"simulation ([\d.]+) s, "
                     r"identification ([\d.]+) s, report ([\d.]+) s", err)
    assert done, err
    wall, *phases = (float(x) for x in done.groups())
    assert outer - 1.0 <= wall <= outer + 0.05 and sum(phases) <= wall + 0.3
    assert not list(tmp_path.glob("*.svg"))  # PNG unless --svg
    doc = json.loads(out)
    assert doc["scenario"] == "f14-3211" and len(doc["cases"]) == 8
    assert (tmp_path / "results.sqlite").exists() and (tmp_path / "summary.md").exists()
    # a second run into the same folder keeps the finished runs and says what to do
    code, _, err = _cli(capsys, "run", ROOT / "scenarios" / "f14_3211.toml", "--out", tmp_path)
    assert code == 2 and "pass --resume" in err and len(err.strip().splitlines()) == 1


def test_truth_command(capsys):
    code, out, _ = _cli(capsys, "truth", ROOT / "scenarios" / "f14_3211.toml", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["truths"][0]["truth"]["cost"] < 10


def test_verdict_command(capsys):
    code, out, _ = _cli(capsys, "verdict", "--zeta", 0.641, "--omega", 1.034, "--tau", 0.0627,
                        "--n-alpha", 3.1, "--category", "C", "--class", "IV", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["level"] == 1 and doc["criteria"]["time_delay"] == 1
    assert doc["class"] == "IV"
    # Category C needs the class: one line naming the option
    code, _, err = _cli(capsys, "verdict", "--zeta", 0.641, "--omega", 1.034, "--tau", 0.0627,
                        "--n-alpha", 3.1, "--category", "C")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--class must be given" in err
    # an unstable LOES is graded: worse than Level 3, with its reason
    code, out, _ = _cli(capsys, "verdict", "--zeta", -0.1, "--omega", 1.0, "--tau", 0.0,
                        "--n-alpha", 3.1, "--category", "A")
    assert code == 0 and "Level 4 overall" in out and "unstable" in out


def test_list(capsys):
    code, out, _ = _cli(capsys, "list")
    assert code == 0 and "czt-eem-oem" in out and "fft-ls" in out and "3211" in out


def test_console_script_bad_scenario_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = 1\n")
    proc = subprocess.run([sys.executable, "-m", "bench", "run", str(bad)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "name: missing (required)" in proc.stderr
    assert not (tmp_path / "reports").exists()  # nothing half-written


def test_verdict_from_an_identify_document(capsys, tmp_path):
    csv_path = sidpac_csv()
    ident = tmp_path / "est.json"
    code, _, _ = _cli(capsys, "identify", csv_path, "--time", "time_s", "--input", "stick",
                      "--output", "q_true", "--band", 0.126, 6.28, "--points", 50,
                      "--json", ident)
    assert code == 0
    code, out, _ = _cli(capsys, "verdict", "--estimate", ident, "--airspeed", 250.0,
                        "--category", "A", "--json", "-")
    doc = json.loads(out)
    # SIDPAC's LOES: zeta 0.318 is below the Category A Level 1 floor 0.35, above Level 2's 0.25
    assert code == 0 and doc["criteria"]["damping"] == 2 and doc["criteria"]["time_delay"] == 2
    code, _, err = _cli(capsys, "verdict", "--category", "A", "--n-alpha", 3.0)
    assert code == 2 and "--zeta, --omega, --tau: required" in err
    code, _, err = _cli(capsys, "verdict", "--estimate", tmp_path / "none.json", "--category", "A")
    assert code == 2 and "none.json: no such file" in err


@pytest.mark.parametrize("mutate,expected", [
    (lambda c: c.update(y=np.zeros_like(c["y"])), "column 'y': the output is constant"),
    (lambda c: c.update(u=c["u"] * 1e-300), "column 'u': peak magnitude"),
])
def test_identify_degenerate_records(tmp_path, capsys, good_columns, mutate, expected):
    mutate(good_columns)
    path = _write_csv(tmp_path / "rec.csv", good_columns)
    code, _, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u", "--output", "y")
    assert code == 2 and len(err.strip().splitlines()) == 1 and expected in err, err


@pytest.mark.parametrize("args,expected", [
    (["--output", "u"], "--input and --output name the same column 'u'"),
    (["--output", "y", "--points", "100000"], "--points: from 8 to 4000"),
    (["--output", "y", "--tau-max", "-1"], "--tau-max: from 0 to 2.0 s"),
])
def test_identify_bad_options(tmp_path, capsys, good_columns, args, expected):
    path = _write_csv(tmp_path / "rec.csv", good_columns)
    code, _, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u", *args)
    assert code == 2 and expected in err, err


def test_identify_folder_instead_of_file(capsys, tmp_path):
    code, _, err = _cli(capsys, "identify", tmp_path, "--time", "t", "--input", "u",
                        "--output", "y")
    assert code == 2 and "a folder, not a CSV file" in err


def test_identify_csv_header_rules(tmp_path, capsys, good_columns):
    path = _write_csv(tmp_path / "rec.csv", good_columns)
    text = path.read_text()
    path.write_text(text.replace("t,u,y", "t,u,u", 1))   # a column named twice is ambiguous
    code, out, err = _cli(capsys, "identify", path, "--time", "t", "--input", "u",
                          "--output", "y")
    assert code == 2 and out == "" and err.strip().endswith(
        f"{path}: the header names column 'u' twice")
    args = ("--time", "t", "--input", "u", "--output", "y", "--json", "-", "--allow-failed")
    path.write_text(text)
    _, plain, _ = _cli(capsys, "identify", path, *args)
    path.write_text("\ufeff" + text, encoding="utf-8")   # a spreadsheet's byte order mark
    code, out, err = _cli(capsys, "identify", path, *args)
    assert code == 0 and json.loads(out) == json.loads(plain), err


def test_run_bad_plant_writes_nothing(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "scenarios" / "f16_3211.toml").read_text().replace(
        'model = "../models/f16.toml"',
        f'model = "{ROOT / "models" / "f16.toml"}"\ninput_property = "fcs/elevator-cmd-nrm"'))
    code, _, err = _cli(capsys, "validate", bad)
    assert code == 2 and f"{bad}: plant.input_property" in err
    assert len(err.strip().splitlines()) == 1  # one problem, said once for all 8 cases
    code, _, err = _cli(capsys, "run", bad, "--out", tmp_path / "out")
    assert code == 2 and "did you mean 'fcs/elevator-cmd-norm'" in err
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("x")
    code, _, err = _cli(capsys, "run", ROOT / "scenarios" / "f14_3211.toml", "--out",
                        tmp_path / "file")
    assert code == 2 and "exists and is not a folder" in err


def test_check_json_stdout_is_one_document(capsys, tmp_path):
    out = tmp_path / "r"
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "2", "--out",
                 str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    base = tmp_path / "b.json"
    main(["check", str(out), "--baseline", str(base), "--update"])
    capsys.readouterr()
    code, stdout, _ = _cli(capsys, "check", out, "--baseline", base, "--json", "-")
    assert code == 0 and json.loads(stdout)["passed"] is True


def test_identify_removes_trim_offsets(tmp_path, capsys):
    from bench.inputs import make_input
    from bench.plants import tf

    plant = tf.build({"kind": "tf", "num": [0.4, 0.1], "den": [1, 0.9, 2.0], "delay_s": 0.2})
    t = np.arange(30 * 32) / 32.0
    u = make_input("3211", t, pulse_s=1.1, start_s=2.0)
    y = plant.simulate(t, u).outputs
    path = _write_csv(tmp_path / "trim.csv", {"t": t, "u": u + 0.3, "y": y + 1.2})
    args = ["identify", path, "--time", "t", "--input", "u", "--output", "y", "--hold", "zoh",
            "--end-terms", "off", "--json", "-"]
    code, out, _ = _cli(capsys, *args, "--remove-offset", "initial")
    est = json.loads(out)["estimate"]
    assert code == 0 and est["a0"] == pytest.approx(2.0, rel=5e-3)
    assert est["tau_s"] == pytest.approx(0.2, abs=2e-3)
    code, out, _ = _cli(capsys, *args)  # the offsets left in: not the plant's LOES
    assert abs(json.loads(out)["estimate"]["a0"] / 2.0 - 1) > 0.05


@pytest.mark.parametrize("argv", [
    ["run"], ["frob"], ["run", "scenarios/f14_3211.toml", "--seeds", "abc"],
    ["identify", "x.csv", "--method", "nope"]])
def test_usage_errors_are_one_line(capsys, argv):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    _, err = capsys.readouterr()
    assert stop.value.code == 2 and err.count("\n") == 1 and "--help" in err


def test_unwritable_json_target_is_refused_before_any_work(capsys, tmp_path):
    (tmp_path / "afile").write_text("")
    scenario = ROOT / "scenarios" / "f14_3211.toml"
    for target, rule in ((tmp_path, "is a folder"), (tmp_path / "afile" / "x.json",
                                                      "is not a folder")):
        code, out, err = _cli(capsys, "run", scenario, "--seeds", 1, "--out",
                              tmp_path / "study", "--json", target)
        assert code == 2 and rule in err and err.count("\n") == 1
    assert not (tmp_path / "study").exists()  # refused before the study started


def test_verdict_errors_name_the_option(capsys):
    code, _, err = _cli(capsys, "verdict", "--zeta", 0.6, "--omega", -1, "--tau", 0.05,
                        "--category", "A", "--n-alpha", 20)
    assert code == 2 and err.startswith("loes-bench verdict: --omega must be")
    code, _, err = _cli(capsys, "verdict", "--zeta", 0.6, "--omega", 1, "--tau", 0.05,
                        "--category", "A")
    assert code == 2 and "--n-alpha" in err
