"""The league table (bench.report.league) against hand computations on a hand-made store, the
``compare`` command's output and exit codes, and the comparison section in summary.md and in
report.html, rendered by headless Chromium."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_fq_report import _browser, chromium  # noqa: F401  (the fixture)

from bench import cli, loes
from bench.report import league as lg
from bench.report import tables as report
from bench.report.labels import case_words
from bench.score.stats import std_rel_se
from bench.study.store import SCHEMA_VERSION, RunResult, Store

TRUTH = {"zeta": 0.7, "omega": 2.0, "inv_t": 1.0, "tau": 0.05}
# per method: (converged, zeta, zeta's standard error) of runs 0..3; omega, tau and 1/T_theta2
# stay at the truth, their standard errors at 1 % of it
RUNS = {
    "czt-eem-oem": [(True, 0.70, 0.02), (True, 0.72, 0.02), (True, 0.68, 0.01),
                    (True, 0.74, 0.04)],
    "fft-ls": [(True, 0.80, 0.05), (True, 0.60, 0.05), (True, 0.70, 0.05), (False, 0.0, 0.0)],
}


def _loes_dict(zeta, omega, inv_t, tau):
    theta = loes.from_modal(zeta, omega, inv_t, tau)
    return {**dict(zip(loes.PARAMS, map(float, theta), strict=True)), **loes.derived(theta)}


def _hand_made_store(path: Path, runs=RUNS) -> Store:
    store = Store(path / "results.sqlite")
    store.set_meta({"schema_version": SCHEMA_VERSION, "scenario": "hand-made",
                    "scenario_digest": "0",
                    "seed": 0, "seeds": 4, "report": {}, "provenance": {}})
    truth = {**_loes_dict(**TRUTH), "cost": 1.0, "criterion": "values"}
    cases = [({"excitation": "3211", "noise.level": 0.2, "identify.method": m}, m)
             for m in runs]
    cases.append(({"excitation": "3211", "noise.level": 0.3, "identify.method": "fft-ls"},
                  "fft-ls"))  # alone in its group: not in the league
    rows = []
    for i, (params, method) in enumerate(cases):
        label = ", ".join(f"{k}={v}" for k, v in params.items())  # as bench.scenario names it
        store.put_case(i, label, params, "rec", truth, {"truth_complex_ls": None})
        for k, (converged, zeta, se) in enumerate(runs[method]):
            est = _loes_dict(**{**TRUTH, "zeta": zeta}) if converged else {}
            std_error = ({"zeta": se, "omega_rad_s": 0.02, "tau_s": 5e-4,
                          "inv_t_theta2_rad_s": 0.01} if converged else {})
            rows.append(RunResult(i, k, method, accepted=converged,
                                  refusal=None if converged else "identifier_failed",
                                  failure=None if converged else "identifier_failed",
                                  identifier_converged=converged,
                                  reason="" if converged else "failed: test", estimate=est,
                                  std_error=std_error, cost=0.0, iterations=1,
                                  seconds=0.001 * (k + 1),
                                  extra={"fit_cost_ratio": 1.0 + k} if converged else {}))
    store.put_runs(rows)
    return store


def test_case_words():
    assert case_words({"input.kind": "3211", "noise.level": 0.2,
                       "identify.method": "czt-eem-oem"}) == "3-2-1-1, 20 % noise, czt-eem-oem"
    assert (case_words({"noise.level": 0.0, "setup": "F-16, sweep", "record.rate_hz": 64.0})
            == "F-16, sweep, record.rate_hz 64.0, 0 % noise")


def test_league_numbers_against_hand_computations(tmp_path):
    with _hand_made_store(tmp_path) as store:
        table = lg.league(store)
    json.dumps(table, allow_nan=False)
    (group,) = table["groups"]  # the 30 % case has one method: left out
    assert group["case"] == "3-2-1-1, 20 % noise"
    a, b = group["methods"]
    assert (a["method"], b["method"]) == ("czt-eem-oem", "fft-ls")
    za, zb = a["quantities"]["zeta"], b["quantities"]["zeta"]
    # czt-eem-oem: zeta 0.70, 0.72, 0.68, 0.74 against 0.7; mean 0.71
    assert za["bias"] == pytest.approx(0.01, abs=1e-12)
    assert za["std"] == pytest.approx(math.sqrt(0.002 / 3), rel=1e-9)
    assert za["rmse"] == pytest.approx(math.sqrt(0.0024 / 4), rel=1e-9)
    assert za["error_bar_ratio"] == pytest.approx(math.sqrt(0.002 / 3) / 0.0225, rel=1e-9)
    # |x - 0.71| <= 1.96 SE: 0.01 <= 0.039, 0.01 <= 0.039, 0.03 > 0.0196, 0.03 <= 0.078
    assert za["coverage"] == 0.75
    assert a["converged_fraction"] == 1.0 and b["converged_fraction"] == 0.75
    assert a["ms_per_identification"] == pytest.approx(2.5, rel=1e-12)  # 1, 2, 3, 4 ms
    assert b["ms_per_identification"] == pytest.approx(2.5, rel=1e-12)  # the failed run too
    assert a["j_ratio_median"] == 2.5 and b["j_ratio_median"] == 2.0  # converged runs only
    # fft-ls: zeta 0.80, 0.60, 0.70 (run 3 failed): mean 0.70, std 0.1; |x - 0.7| = 0.1, 0.1, 0
    # against 1.96 x 0.05 = 0.098: only run 2 covers the mean
    assert zb["bias"] == pytest.approx(0.0, abs=1e-12)
    assert zb["std"] == pytest.approx(0.1, rel=1e-9)
    assert zb["coverage"] == pytest.approx(1 / 3, rel=1e-12)
    # omega at the truth in every run: no scatter, bias 0, every interval covers the mean
    assert a["quantities"]["omega_rad_s"]["std"] == 0.0
    assert a["quantities"]["omega_rad_s"]["coverage"] == 1.0

    d = next(d for d in group["differences"] if d["quantity"] == "zeta")
    assert (d["a"], d["b"]) == ("czt-eem-oem", "fft-ls")
    ratio = 0.1 / math.sqrt(0.002 / 3)
    # czt-eem-oem's kurtosis is under 3 (floored to normal's), fft-ls has too few runs for one
    rel = math.hypot(math.sqrt(2 / 12), math.sqrt(2 / 8))
    assert rel == pytest.approx(math.hypot(std_rel_se(za["kurtosis"], 4), std_rel_se(None, 3)))
    assert d["std_ratio"] == pytest.approx(ratio, rel=1e-9)
    assert d["std_ratio_ci"] == pytest.approx([ratio * math.exp(-1.96 * rel),
                                               ratio * math.exp(1.96 * rel)], rel=1e-9)
    assert d["std_differs"]  # the lower end, 1.09, is above 1
    # RMSE over the common runs 0, 1, 2: errors 0, 0.02, -0.02 against 0.1, -0.1, 0
    assert d["common_runs"] == 3
    assert d["rmse_diff"] == pytest.approx(math.sqrt(0.02 / 3) - math.sqrt(0.0008 / 3),
                                           rel=1e-9)
    lo, hi = d["rmse_diff_ci"]
    assert lo <= d["rmse_diff"] <= hi
    # omega and tau sit at the truth for both: nothing differs
    for other in group["differences"]:
        if other["quantity"] != "zeta":
            assert not other["std_differs"] and not other["rmse_differs"]
            assert other["rmse_diff"] == pytest.approx(0.0, abs=1e-12)


def test_paired_bootstrap_is_seeded_and_pairs_the_runs(tmp_path):
    # fft-ls = czt-eem-oem's run k plus an offset: the RMSE difference is the same sign in every
    # pair, so a paired interval excludes 0 even with 12 runs of wide scatter
    rng = np.random.default_rng(1)
    zeta = 0.7 + 0.2 * rng.standard_normal(12)
    runs = {"czt-eem-oem": [(True, float(z), 0.2) for z in zeta],
            "fft-ls": [(True, float(z) + 0.05 * np.sign(z - 0.7), 0.2) for z in zeta]}
    with _hand_made_store(tmp_path, runs) as store:
        first, again = lg.league(store), lg.league(store)
    assert first == again
    d = next(d for d in first["groups"][0]["differences"] if d["quantity"] == "zeta")
    assert d["rmse_differs"] and d["rmse_diff_ci"][0] > 0
    # the scatter of each alone is wide: the stds' ratio is within its own uncertainty
    assert not d["std_differs"]
    (diffs,) = [b for b in lg.league_blocks(first) if b.kind == "table"][1:]
    (row,) = diffs.rows
    assert row[:2] == ("3-2-1-1, 20 % noise", "fft-ls vs czt-eem-oem")
    ratio, rmse = row[2].split(" / ")
    assert not ratio.endswith("*") and rmse.endswith(" *")


def test_compare_command(tmp_path, capsys):
    with _hand_made_store(tmp_path):
        pass
    assert cli.main(["compare", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # the ranking first: the least RMSE per quantity, the lead against its bootstrap interval
    assert out.startswith("# hand-made: method comparison\n\n## Ranking")
    assert ("| 3-2-1-1 | 20 % | zeta | czt-eem-oem 0.024 | fft-ls 0.082 | no (95 % interval "
            "-0.0200 to +0.1000) | czt-eem-oem |") in out  # 3 runs: the lead is within it
    assert "## Method comparison" not in out and "--full" in out
    assert cli.main(["compare", str(tmp_path), "--full"]) == 0
    out = capsys.readouterr().out
    assert out.index("## Ranking") < out.index("## Method comparison")
    assert "| 3-2-1-1, 20 % noise | czt-eem-oem | 100% | 2.50 | 2.50 |" in out
    # zeta: std ratio 0.1 / sqrt(0.002 / 3), RMSE sqrt(0.02 / 3) - sqrt(0.0008 / 3)
    assert "| 3-2-1-1, 20 % noise | fft-ls vs czt-eem-oem | 3.87x * / +0.0653 |" in out
    assert cli.main(["compare", str(tmp_path), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema_version"] == 1 and len(doc["groups"]) == 1


def test_compare_exit_codes(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["compare", str(empty)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "results.sqlite: no result store" in err[0]
    one = tmp_path / "one"
    one.mkdir()
    with _hand_made_store(one, {"fft-ls": RUNS["fft-ls"]}):
        pass
    assert cli.main(["compare", str(one)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no case was run with more than one method" in err[0]


@pytest.fixture
def written(tmp_path):
    with _hand_made_store(tmp_path) as store:
        report.write_report(store, tmp_path)
    return tmp_path


def test_headline_ranks_by_rmse(tmp_path):
    with _hand_made_store(tmp_path) as store:
        (item,) = lg.headline(lg.league(store))
    text = "".join(s.text for s in item)
    # RMSE of zeta: sqrt(0.0024 / 4) = 0.024 against sqrt(0.02 / 3) = 0.082
    assert text.startswith("3-2-1-1, 20 % noise, least RMSE against the MIL-STD truth: zeta: "
                           "czt-eem-oem 0.024 ")
    assert "fft-ls 0.082 (" in text


def test_summary_has_the_comparison_and_its_plot(written):
    md = (written / "summary.md").read_text()
    assert "## Method comparison" in md and "![std (solid) and RMSE" in md
    # cases in words, not the dotted labels
    assert "| 3-2-1-1, 20 % noise, czt-eem-oem |" in md and "noise.level=" not in md
    assert (written / "league.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (written / "league.svg").exists()  # SVG only on request (report --svg)


def test_comparison_renders_in_headless_chromium(chromium, written, tmp_path):  # noqa: F811
    import matplotlib.image

    url = (written / "report.html").resolve().as_uri()
    shot = tmp_path / "shot.png"
    _browser(chromium, tmp_path, f"--screenshot={shot}", "--window-size=1200,2000", url)
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert float(np.mean(pixels.min(axis=-1) < 0.9)) > 0.05  # not a blank page
    dom = _browser(chromium, tmp_path, "--dump-dom", url).stdout
    assert "Method comparison" in dom
    assert "Differences larger than their Monte Carlo uncertainty" in dom
    assert "3-2-1-1, 20 % noise, czt-eem-oem" in dom and "noise.level=" not in dom
    # the page opens with the verdict and the league chart, the long tables below
    verdict, conditions = dom.index("<h2>Verdict</h2>"), dom.index("<h2>Conditions</h2>")
    assert verdict < dom.index('alt="Std (solid) and RMSE') < conditions
    assert verdict < dom.index("least RMSE against the MIL-STD truth") < conditions
    assert dom.index("Method comparison") > conditions
    assert dom.count('alt="Std (solid) and RMSE') == 1  # not repeated in the summary
