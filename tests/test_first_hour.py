"""Issue 17's commands, part 1-2: identify as the front door (failed fits exit 1, fit quality,
levels, warnings, identify.html), --tau-max as a bound, the runaway fft-ls fit not converged."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from bench import inputs, loes
from bench.cli import main
from bench.identify import czt_eem_oem, fft_ls
from bench.identify.base import Settings
from bench.plants.tf import TfPlant
from bench.record import Record
from bench.score import acceptance

SIDPAC = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sidpac_sst_sweep.csv"
COLUMNS = ["--time", "time_s", "--input", "stick", "--output", "q_measured"]
needs_sidpac = pytest.mark.skipif(not SIDPAC.exists(), reason="the SIDPAC record is not here")


def _record(u_kind="step", num=(1.0, 0.5), tau_s=0.5, noise=0.0):
    dt = 1 / 32
    t = np.arange(0, 30, dt)
    u = inputs.step(t, 1.0, 1.0) if u_kind == "step" else inputs.three_two_one_one(t, 1.0, 1.5, 1.0)
    y = TfPlant(num=list(num), den=[1, 2.8, 4.0], delay_s=tau_s).simulate(t, u).outputs
    y = y + noise * np.std(y) * np.random.default_rng(3).standard_normal(len(y))
    return Record(time_s=t, inputs=u, outputs=y, hold="zoh")


def test_fft_ls_runaway_fit_is_refused_by_the_bench():
    # second-order plant with a 0.5 s delay: the least squares from the fixed start runs away
    # to poles far outside the band with its ftol satisfied; fft-ls says its optimiser stopped,
    # the bench's band rule refuses the estimate (bench.score.acceptance)
    est = fft_ls.identify(_record(), Settings())
    assert est.params["zeta"] > 10  # the runaway the issue saw, reproduced
    assert est.converged
    decision = acceptance.judge(est, tau_max_s=2.0, record_s=30.0)
    assert decision.refusal == "pole_outside_band" and "outside [0.1, 10] rad/s" in decision.detail


def test_fft_ls_good_fit_stays_converged():
    # the same plant driven by a 3-2-1-1 is fitted exactly: the rule does not touch it
    est = fft_ls.identify(_record("3211"), Settings())
    assert est.converged and acceptance.judge(est, tau_max_s=2.0, record_s=30.0).accepted
    assert est.params["tau_s"] == pytest.approx(0.5, abs=0.01)


def test_poles_in_band():
    assert loes.poles_in_band(loes.from_modal(0.7, 1.0, 0.5, 0.0), (0.1, 10.0))
    assert not loes.poles_in_band(loes.from_modal(653.0, 1134.0, 0.5, 0.0), (0.1, 10.0))
    assert not loes.poles_in_band(loes.from_modal(0.7, 20.0, 0.5, 0.0), (0.1, 10.0))


def test_tau_max_bounds_the_oem_delay():
    rec = _record("3211", tau_s=0.19, noise=0.05)
    free = czt_eem_oem.identify(rec, Settings())
    assert free.params["tau_s"] > 0.15
    bounded = czt_eem_oem.identify(rec, Settings(tau_max_s=0.1))
    assert bounded.params["tau_s"] <= 0.1
    assert bounded.extra["tau_on_bound"]


@needs_sidpac
def test_failed_fit_exits_1_with_reason(capsys):
    rc = main(["identify", str(SIDPAC), *COLUMNS, "--band", "0.02", "1.0"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "NOT converged" in out and "warning: unstable LOES" in out
    assert "the fit failed" in err and "--allow-failed" in err
    assert main(["identify", str(SIDPAC), *COLUMNS, "--band", "0.02", "1.0",
                 "--allow-failed"]) == 0


@needs_sidpac
def test_a_delay_on_tau_max_is_refused_with_the_bound_warning(capsys, tmp_path):
    # the bench's rule: a delay at the user's upper bound is on an artificial bound (on_bound)
    rc = main(["identify", str(SIDPAC), *COLUMNS, "--tau-max", "0.1", "--category", "A",
               "--n-alpha", "5", "--report", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 1
    assert float(re.search(r"tau_s\s+(\S+)", out).group(1)) <= 0.1
    assert "warning: tau_s 0.1 s is on its bound" in out
    assert "refused: on_bound: tau_s 0.1 at or beyond tau_max_s 0.1" in err
    html = (tmp_path / "identify.html").read_text()
    assert "warning: tau_s 0.1 s is on its bound" in html


@needs_sidpac
def test_identify_prints_fit_quality_levels(capsys, tmp_path):
    rc = main(["identify", str(SIDPAC), *COLUMNS, "--category", "A",
               "--n-alpha", "5", "--report", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    j = float(re.search(r"MIL-STD-1797A J = (\S+) against", out).group(1))
    md = (tmp_path / "identify.md").read_text()
    assert f"J = {j:.3g}" in md  # the printout's J is the report's J
    assert "objective (the identifier's" in out and "Level" in out
    assert re.search(r"CAP \S+ 1/\(g s\^2\).*Level 1 0.28..3.6", out)
    assert "![" in md and "(identify_time.png)" in md and "(identify_bode.png)" in md
    html = (tmp_path / "identify.html").read_text()
    assert html.count("data:image/png;base64,") == 2


def test_help_shows_every_identify_default(capsys):
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for option in ("--band LO HI", "--points", "--tau-max"):
        assert re.search(re.escape(option) + r".*?\(default", out), option


def test_every_option_default_is_in_help():
    from bench.cli import _parser

    parser = _parser(with_settings=True)
    subs = next(a for a in parser._actions if a.dest == "command").choices
    for name, sub in subs.items():
        entries = re.split(r"\n  (?=-)", sub.format_help())  # one entry per option
        for action in sub._actions:
            if action.option_strings and action.default not in (None, False, "==SUPPRESS=="):
                flag = action.option_strings[-1]
                entry = next(e for e in entries if e.split()[0].rstrip(",") in
                             action.option_strings)
                assert "default" in entry, (name, flag)


ROOT = Path(__file__).resolve().parents[1]


def _csv_rows(text):
    import csv
    import io

    return list(csv.DictReader(io.StringIO(text)))


def test_run_writes_under_results_by_scenario_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "2",
                 "--workers", "1"]) == 0
    assert (tmp_path / "results" / "f14-3211" / "summary.md").exists()
    assert not (tmp_path / "reports").exists()
    assert "results/" in (ROOT / ".gitignore").read_text().split()


def test_resume_with_fewer_seeds_reports_and_export_agree(tmp_path, capsys):
    out = tmp_path / "study"
    scenario = str(ROOT / "scenarios" / "f14_3211.toml")
    for seeds in ("4", "2"):
        assert main(["run", scenario, "--seeds", seeds, "--out", str(out), "--workers", "1",
                     "--resume"]) == 0
    capsys.readouterr()
    assert main(["export", str(out)]) == 0
    rows = _csv_rows(capsys.readouterr().out)
    doc = __import__("json").loads((out / "results.json").read_text())
    for i, case in enumerate(doc["cases"]):
        assert case["runs"] == 2 == sum(r["case_index"] == str(i) for r in rows)
    # the varied parameters are columns
    assert {r["noise.level"] for r in rows} == {"0.0", "0.1", "0.2", "0.3"}
    assert {r["identify.method"] for r in rows} == {"czt-eem-oem", "fft-ls"}


def test_export_format_from_extension_and_mismatch(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "1", "--out",
                 str(out), "--workers", "1"]) == 0
    assert main(["export", str(out), "--to", str(tmp_path / "x.json")]) == 0
    assert __import__("json").loads((tmp_path / "x.json").read_text())["runs"]
    assert main(["export", str(out), "--to", str(tmp_path / "x.csv")]) == 0
    assert (tmp_path / "x.csv").read_text().startswith("case_index,")
    capsys.readouterr()
    assert main(["export", str(out), "--to", str(tmp_path / "y.json"), "--format", "csv"]) == 2
    err = capsys.readouterr().err
    assert "--format csv" in err and ".json" in err and not (tmp_path / "y.json").exists()


def _fmu_scenario(tmp_path, fmu_path):
    text = (ROOT / "scenarios" / "fmu_pitch_3211.toml").read_text()
    text = text.replace('path = "../build/fmu/pitch_fbw.fmu"', f'path = "{fmu_path}"')
    text = text.replace('"../models/', f'"{ROOT / "models"}/')
    path = tmp_path / "fmu.toml"
    path.write_text(text)
    return path


def test_missing_shipped_fmu_is_built_on_demand(tmp_path, monkeypatch, capsys):
    from bench.tools import fmu_build

    target = tmp_path / "build" / "fmu" / "pitch_fbw.fmu"
    monkeypatch.setattr(fmu_build, "DEFAULT_OUT", target)
    assert main(["validate", str(_fmu_scenario(tmp_path, target))]) == 0, capsys.readouterr()
    assert target.is_file()


def test_missing_shipped_fmu_that_cannot_be_built_names_the_command(tmp_path, monkeypatch,
                                                                     capsys):
    from bench.tools import fmu_build

    target = tmp_path / "build" / "fmu" / "pitch_fbw.fmu"
    monkeypatch.setattr(fmu_build, "DEFAULT_OUT", target)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert main(["validate", str(_fmu_scenario(tmp_path, target))]) == 2
    err = capsys.readouterr().err
    assert "plant.path" in err and "`python -m bench.tools.fmu_build`" in err
    assert len(err.strip().splitlines()) == 1


def test_no_reference_to_files_outside_the_repository(capsys):
    pattern = re.compile(r"CONTRACT\.md|CONTRACT\b|PAPER\.md|\.\./shared")
    for folder in ("bench", "models", "scenarios"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in (".py", ".toml", ".j2", ".xml", ".c", ".md"):
                assert not pattern.search(path.read_text(errors="replace")), path
    from bench.cli import _parser

    parser = _parser(with_settings=True)
    subs = next(a for a in parser._actions if a.dest == "command").choices
    for text in [parser.format_help(), *(sub.format_help() for sub in subs.values())]:
        assert not pattern.search(text)


def _readme_commands() -> dict[str, str]:
    """``loes-bench CMD ...`` synopsis of each command in the command reference
    (``docs/commands.md``: a line and its indented continuation lines)."""
    text = (ROOT / "docs" / "commands.md").read_text()
    block = text.split("## Commands", 1)[1].split("```text\n", 1)[1].split("```", 1)[0]
    out: dict[str, str] = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"loes-bench (\w+)(.*)", line)
        if m:
            current = m.group(1)
            out[current] = m.group(2)
        elif current and line.startswith("  "):
            out[current] += " " + line.strip()
    return out


def test_readme_command_list_agrees_with_help():
    from bench.cli import _parser

    parser = _parser(with_settings=True)
    subs = next(a for a in parser._actions if a.dest == "command").choices
    readme = _readme_commands()
    assert set(readme) == set(subs)
    for name, sub in subs.items():
        documented = set(re.findall(r"(--[a-z][a-z0-9-]*)", readme[name].split("#")[0]))
        options = {o for a in sub._actions for o in a.option_strings if o.startswith("--")}
        options -= {"--help"}
        options = {o for o in options if not o.startswith("--no-")}  # negated booleans
        assert documented == options, (name, documented ^ options)


def test_readme_identify_example_runs_on_the_shipped_record(capsys, monkeypatch, tmp_path):
    import shlex

    line = next(ln.strip()[2:] for ln in (ROOT / "README.md").read_text().splitlines()
                if ln.strip().startswith("$ loes-bench identify examples/"))
    monkeypatch.chdir(ROOT)
    assert main(shlex.split(line)[1:]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "NOT converged" not in out and "Level" in out
    # the shipped record is the one its script makes
    from bench.tools.make_example import make_example

    made = make_example(tmp_path / "f16_3211.csv")
    assert made.read_text() == (ROOT / "examples" / "f16_3211.csv").read_text()


def test_interval_across_a_level_boundary_is_a_warning():
    from bench.cli import _identify_warnings
    from bench.score import verdict

    est = {"b1": 1.0, "b0": 0.5, "a1": 1.4, "a0": 4.0, "tau_s": 0.05, "zeta": 0.35,
           "omega_rad_s": 2.0, "inv_t_theta2_rad_s": 0.5}
    est["zeta"] = 0.36
    se = dict.fromkeys(est, 1e-6) | {"zeta": 0.02}
    v = verdict.verdict(0.36, 2.0, 0.05, 5.0, "A").to_dict()
    doc = {"converged": True, "reason": "", "estimate": est, "std_error": se,
           "method": "czt-eem-oem", "verdict": v}
    warnings = _identify_warnings(doc, Settings())
    assert len(warnings) == 1 and "95 % interval of zeta" in warnings[0]
    assert "Level 1, 2" in warnings[0]
    doc["std_error"] = dict.fromkeys(est, 1e-6)
    assert _identify_warnings(doc, Settings()) == []


def test_every_missing_column_at_once_with_the_columns_there(capsys):
    csv_path = str(ROOT / "examples" / "f16_3211.csv")
    assert main(["identify", csv_path, "--time", "tim", "--input", "stik", "--output", "q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    for part in ("--time 'tim'", "--input 'stik'", "--output 'q'",
                 "the columns are time_s, stick, q_deg_s"):
        assert part in err


def test_semicolon_separated_file_is_named(tmp_path, capsys):
    path = tmp_path / "semi.csv"
    path.write_text("time_s;stick;q\n" + "".join(f"{k / 32};{k % 3};{k % 5}\n"
                                                 for k in range(100)))
    assert main(["identify", str(path), "--time", "time_s", "--input", "stick",
                 "--output", "q"]) == 2
    assert "semicolon-separated" in capsys.readouterr().err


def test_time_in_milliseconds_is_named(tmp_path, capsys):
    lines = (ROOT / "examples" / "f16_3211.csv").read_text().splitlines()
    rows = [lines[0]] + [",".join([str(float(r.split(",")[0]) * 1000), *r.split(",")[1:]])
                         for r in lines[1:]]
    path = tmp_path / "ms.csv"
    path.write_text("\n".join(rows) + "\n")
    assert main(["identify", str(path), "--time", "time_s", "--input", "stick",
                 "--output", "q_deg_s"]) == 2
    err = capsys.readouterr().err
    assert "looks like milliseconds" in err and "31.25" in err


def test_verdict_tau_above_2_s_is_questioned(capsys):
    assert main(["verdict", "--zeta", "0.7", "--omega", "3", "--tau", "50", "--n-alpha", "10",
                 "--category", "A"]) == 2
    err = capsys.readouterr().err
    assert "tau is in seconds" in err and "0.05 s" in err
    assert main(["verdict", "--zeta", "0.7", "--omega", "3", "--tau", "0.05", "--n-alpha",
                 "10", "--category", "A"]) == 0


def test_one_run_shows_no_scatter_and_measured_n_alpha_is_labelled(tmp_path, capsys):
    from bench.report.page import _flight_condition_text

    out = tmp_path / "one"
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "1", "--out",
                 str(out), "--workers", "1"]) == 0
    summary = (out / "summary.md").read_text()
    assert "± n/a" in summary and "± 0.000" not in summary
    assert "± n/a" in (out / "report.html").read_text()
    fc = {"category": "A", "n_alpha_g_per_rad": 13.18,
          "n_alpha_source": "measured nz / alpha of the clean record"}
    assert "(measured nz / alpha of the clean record)" in _flight_condition_text(fc)
    assert "(given in [plant.flight_condition])" in _flight_condition_text(
        {"category": "A", "n_alpha_g_per_rad": 5.0})


# --- item 5: reports from the data (the study's own files) -----------------------------------
_NO_FC = """schema_version = 1
name = "no-flight-condition"
seed = 1
seeds = 2
[plant]
kind = "tf"
gain = 1.0
num_factors = [0.5]
den_factors = [[0.7, 1.5]]
delay_s = 0.05
[input]
kind = "3211"
pulse_s = 1.0
[record]
rate_hz = 32.0
duration_s = 20.0
[noise]
level = 0.1
[identify]
method = "czt-eem-oem"
band_rad_s = [0.1, 10.0]
[truth]
criterion = "mil-std-1797a"
band_rad_s = [0.1, 10.0]
"""


@pytest.fixture(scope="module")
def no_fc_study(tmp_path_factory):
    """A one-case study of a tf plant without a flight condition, noise not varied."""
    base = tmp_path_factory.mktemp("nofc")
    (base / "nofc.toml").write_text(_NO_FC)
    assert main(["run", str(base / "nofc.toml"), "--out", str(base / "out"), "--workers",
                 "1"]) == 0
    return base / "out"


@pytest.fixture(scope="module")
def f14_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("f14") / "out"
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "2", "--out",
                 str(out), "--workers", "1"]) == 0
    return out


def test_no_flight_condition_says_no_category_was_given(no_fc_study):
    for name in ("summary.md", "report.html"):
        text = (no_fc_study / name).read_text()
        assert "No case could be judged: no flight-phase category was given" in text, name
        # Gibson's region's own scope ("for Category A precision pitch tracking", "Category A
        # only") names no judged case
        assert not re.search(r"Category [ABC]\b(?! only| precision)", text), name


def test_summary_md_carries_the_levels_of_fq_json(f14_study):
    import json

    summary = (f14_study / "summary.md").read_text()
    assert "## Flying qualities (MIL-STD-1797A 4.2.1.2)" in summary
    cases = json.loads((f14_study / "fq.json").read_text())["cases"]
    rows = [ln for ln in summary.splitlines()
            if re.match(r"\| \d+% \| (czt-eem-oem|fft-ls) \|", ln)]
    judged = [ev for ev in cases if not ev.get("skipped")]
    assert judged and len(rows) == len(judged)
    for ev in judged:
        noise = f"{float(ev['params']['noise.level']):.0%}"
        row = next(r for r in rows
                   if r.startswith(f"| {noise} | {ev['params']['identify.method']} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[2] == ev["category"] and cells[3] == str(ev["truth"]["level"])
        assert cells[5:9] == [f"{ev['level_fractions'][k]:.0%}" for k in ("1", "2", "3", "4")]


@pytest.mark.parametrize("study", ["f14_study", "no_fc_study"])
def test_html_embeds_every_plot_the_run_made(study, request):
    import base64

    out = request.getfixturevalue(study)
    html = (out / "report.html").read_text()
    embedded = set(re.findall(r'src="data:image/png;base64,([^"]+)"', html))
    made = {base64.b64encode(p.read_bytes()).decode("ascii") for p in out.glob("*.png")}
    assert {"time_histories.png", "bode.png"} <= {p.name for p in out.glob("*.png")}
    assert made and made == embedded


def test_cap_chart_titles_fit_in_the_figure(f14_study, monkeypatch):
    from bench.report import fq_plots
    from bench.study.store import Store

    figures = []
    monkeypatch.setattr(fq_plots, "save_figure", lambda fig, *a, **k: figures.append(fig))
    with Store.open_existing(f14_study) as store:
        fq_plots.cap_zeta_plot(store, f14_study / "again")
    (fig,) = figures
    fig.canvas.draw()
    box = fig.bbox
    texts = [fig._suptitle, *(ax.title for ax in fig.axes)]
    assert any("floors not drawn" in t.get_text() for t in texts)
    for t in texts:
        ext = t.get_window_extent()
        assert ext.x0 >= box.x0 - 0.5 and ext.x1 <= box.x1 + 0.5, t.get_text()
        assert ext.y0 >= box.y0 - 0.5 and ext.y1 <= box.y1 + 0.5, t.get_text()


def test_export_csv_has_the_case_params_when_not_varied(no_fc_study, capsys):
    capsys.readouterr()
    assert main(["export", str(no_fc_study)]) == 0
    rows = _csv_rows(capsys.readouterr().out)
    assert len(rows) == 2
    assert {r["noise.level"] for r in rows} == {"0.1"}
    assert {r["identify.method"] for r in rows} == {"czt-eem-oem"}


# the README's and the documentation's commands in a fresh clone: tests/test_docs.py
