"""Study reports lead with the answer (issue 27): the verdict, then the ranking per plant and
input (least RMSE against the truth, the lead against its paired-bootstrap interval, honest
error bars), then the details; ``compare`` prints the ranking first and the tables with
``--full``; a caveat under 30 seeds; severities in their natural order; cases by labels."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from bench.cli import main
from bench.report.labels import natural_key
from bench.report.league import FEW_SEEDS, ranking

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("lead") / "f14"
    assert main(["run", str(ROOT / "scenarios" / "f14_3211.toml"), "--seeds", "4",
                 "--workers", "1", "--out", str(out)]) == 0
    return out


def test_natural_order_of_severities_and_numbers():
    severities = ["severe", "none", "moderate", "light"]
    assert sorted(severities, key=lambda s: natural_key("turbulence.severity", s)) == [
        "none", "light", "moderate", "severe"]
    assert sorted([0.3, 0.05, 0.1], key=lambda v: natural_key("noise.level", v)) == [
        0.05, 0.1, 0.3]


@pytest.mark.slow
def test_summary_opens_with_verdict_then_ranking_then_details(study):
    text = (study / "summary.md").read_text()
    heads = [ln for ln in text.splitlines() if ln.startswith("## ")]
    assert heads[:3] == ["## Verdict", "## Ranking", "## Conditions and cases"]
    assert len(text.split("## Ranking", 1)[0].splitlines()) <= 8  # a few lines of verdict
    assert f"Caveat: 4 seeds per case, fewer than {FEW_SEEDS}" in text
    assert "cases [" not in text


@pytest.mark.slow
def test_compare_prints_the_ranking_first_and_the_tables_with_full(study, capsys):
    from bench.report.league import league
    from bench.study.store import Store

    assert main(["compare", str(study)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# f14-3211: method comparison\n\n## Ranking")
    assert len(out.splitlines()) < 40 and "## Method comparison" not in out
    with Store.open_existing(study) as store:
        rows = ranking(league(store))
    assert {r["quantity"] for r in rows} == {"zeta", "omega_rad_s", "tau_s"}
    for r in rows:  # the leader has the least RMSE; its interval decides "yes" or "no"
        assert r["best_rmse"] <= r["runner_up_rmse"]
        lo, hi = r["lead_ci"]
        assert r["lead_exceeds_uncertainty"] == (not lo <= 0.0 <= hi)
        assert f"{r['best']} " in out and ("yes (95 % interval" in out or "no (95 %" in out)
    assert main(["compare", str(study), "--full"]) == 0
    full = capsys.readouterr().out
    assert full.index("## Ranking") < full.index("## Method comparison")


@pytest.mark.slow
def test_report_html_first_screen_states_the_best_method_and_its_lead(study, tmp_path):
    exe = shutil.which("chromium")
    if exe is None:
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail("CI is set but `chromium` is not on PATH (apt-get install -y chromium)")
        pytest.skip("`chromium` not on PATH (apt-get install -y chromium)")
    page = (study / "report.html").read_text()
    assert page.index("<h2>Ranking</h2>") < page.index("<h2>Conditions</h2>")
    # a copy with a script: where the ranking table's rows end on a 1280 x 800 screen
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", (
        "<script>window.addEventListener('load', () => {"
        "const t = Array.from(document.querySelectorAll('h2')).find(h => h.textContent == "
        "'Ranking').nextElementSibling.nextElementSibling;"
        "document.body.setAttribute('data-bottom', Math.round(t.getBoundingClientRect().bottom));"
        "document.body.setAttribute('data-rows', t.querySelectorAll('tbody tr').length);"
        "document.body.setAttribute('data-lead', Math.round(document.querySelector('ul.lead')"
        ".getBoundingClientRect().bottom));"
        "});</script></body>")))
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,800",
             "--virtual-time-budget=5000"]
    dom = subprocess.run([exe, *flags, "--dump-dom", probe.as_uri()], capture_output=True,
                         text=True, timeout=180, check=True).stdout
    bottom = int(dom.split('data-bottom="', 1)[1].split('"', 1)[0])
    rows = int(dom.split('data-rows="', 1)[1].split('"', 1)[0])
    lead = int(dom.split('data-lead="', 1)[1].split('"', 1)[0])
    assert rows == 3  # zeta, omega, tau at the highest noise level
    assert lead <= 800  # the verdict: per plant and input the leader and its lead
    assert bottom <= 800, f"the ranking ends at {bottom} px, below the first screen"
