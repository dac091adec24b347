"""Flying-qualities evaluation (bench.score.fq), its plots (bench.report.fq_plots) and the HTML
report (bench.report.page), on a hand-made store with known Levels and on a small real Table 2
study.

Levels are MIL-STD-1797A 4.2.1.2 as implemented in bench.score.verdict (damping MIL-F-8785C
Table IV, CAP and floors Figures 1-3, time delay 0.10 / 0.20 / 0.25 s from MIL-F-8785C 3.5.3).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from bench import loes, scenario
from bench.report import fq_plots
from bench.report import tables as report
from bench.report.blocks import (
    Bullets,
    Heading,
    Image,
    Paragraph,
    Table,
    code,
    spans,
    strong,
    to_markdown,
)
from bench.report.page import write_html
from bench.report.plotting import FORMATS, figure_formats
from bench.score import fq
from bench.study import harness
from bench.study.results import result_document
from bench.study.store import SCHEMA_VERSION, RunResult, Store

ROOT = Path(__file__).resolve().parent.parent

F14_CONDITION = {"altitude_m": 0.0, "mach": 0.18, "airspeed_m_s": 61.25,
                 "n_alpha_g_per_rad": None, "category": "C", "class": "IV",
                 "description": "test"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# --- a hand-made store -----------------------------------------------------------------------
def _loes_dict(zeta, omega, inv_t, tau):
    theta = loes.from_modal(zeta, omega, inv_t, tau)
    return {**dict(zip(loes.PARAMS, map(float, theta), strict=True)), **loes.derived(theta)}


# Category C at 61.25 m/s: 1/T_theta2 = 1 rad/s gives n/alpha = 6.25 g/rad, CAP = 4 / 6.25 = 0.64
# (Level 1 box of MIL-F-8785C Fig. 3, floors 0.853 rad/s and 2.7 g/rad cleared).
GOOD = {"zeta": 0.7, "omega": 2.0, "inv_t": 1.0, "tau": 0.05}
RUNS = [  # (converged, changes to GOOD, expected overall Level or None = not judged)
    (True, {}, 1),
    (True, {"tau": 0.15}, 2),   # time delay Level 2: 0.10 < tau <= 0.20 s
    (True, {"tau": 0.30}, 4),   # worse than Level 3: tau > 0.25 s
    (True, {"zeta": 0.20}, 3),  # damping Level 3 in Category C: 0.15 <= zeta < 0.25
    (False, {}, None),          # not converged: the "no fit" share
    (True, {"inv_t": -0.5}, 4),  # 1/T_theta2 < 0: non-minimum-phase, worse than Level 3
]


def _hand_made_store(path: Path, flight_condition=F14_CONDITION, plant=True) -> Store:
    store = Store(path / "results.sqlite")
    store.set_meta({"schema_version": SCHEMA_VERSION, "scenario": "hand-made",
                    "scenario_digest": "0",
                    "seed": 0, "seeds": len(RUNS), "report": {}, "description": "unit test",
                    "provenance": {}})
    truth = {**_loes_dict(**GOOD), "cost": 0.0, "criterion": "values"}
    info = {"truth_complex_ls": None}
    if flight_condition is not None:
        info["flight_condition"] = flight_condition
    store.put_case(0, "hand-made", {"noise.level": 0.1, "identify.method": "czt-eem-oem"},
                   "rec", truth, info)
    if plant:  # the truth LOES with a small first-order lag added: inside the envelopes
        omega = np.geomspace(0.1, 10.0, 30)
        h = loes.response([truth[k] for k in loes.PARAMS], omega) / (1 + 0.02j * omega)
        store.put_arrays("plant/0", {"omega_rad_s": omega, "re": h.real, "im": h.imag})
    rows = []
    for k, (converged, changes, _) in enumerate(RUNS):
        est = _loes_dict(**{**GOOD, **changes})
        rows.append(RunResult(0, k, "czt-eem-oem", accepted=converged,
                              refusal=None if converged else "identifier_failed",
                              failure=None if converged else "identifier_failed",
                              identifier_converged=converged, estimate=est, cost=0.0,
                              iterations=1, seconds=0.01))
    store.put_runs(rows)
    return store


def test_level_fractions_of_a_hand_made_store(tmp_path):
    with _hand_made_store(tmp_path) as store:
        (ev,) = fq.evaluate_study(store)
    json.dumps(ev, allow_nan=False)  # JSON-able, no NaN
    assert ev["skipped"] is None and ev["category"] == "C" and ev["n_alpha_source"] == "airspeed"
    assert ev["runs"] == 6 and ev["converged"] == 5 and ev["judged"] == 5
    assert ev["not_judged"] == {} and ev["no_fit"] == 1
    assert ev["worse_than_3_reasons"] == {"non_minimum_phase": 1}
    # exact: 6 runs, every one counted: Levels 1, 2, 3, 4, 4 and one without a fit
    sixth = 1 / 6
    assert ev["level_fractions"] == pytest.approx(
        {"1": sixth, "2": sixth, "3": sixth, "4": 2 * sixth, "no_fit": sixth}, abs=1e-15)
    assert ev["criteria_fractions"]["time_delay"] == pytest.approx(
        {"1": 3 * sixth, "2": sixth, "3": 0.0, "4": sixth, "no_fit": sixth}, abs=1e-15)
    assert ev["criteria_fractions"]["damping"] == pytest.approx(
        {"1": 4 * sixth, "2": 0.0, "3": sixth, "4": 0.0, "no_fit": sixth}, abs=1e-15)
    # the non-minimum-phase run has no V / (g T_theta2): its CAP is worse than Level 3
    assert ev["criteria_fractions"]["cap"] == pytest.approx(
        {"1": 4 * sixth, "2": 0.0, "3": 0.0, "4": sixth, "no_fit": sixth}, abs=1e-15)
    for shares in (ev["level_fractions"], *ev["criteria_fractions"].values()):
        assert sum(shares.values()) == pytest.approx(1.0, abs=1e-15)
    assert ev["level_1_fraction_of_converged"] == pytest.approx(1 / 5, abs=1e-15)
    assert ev["truth"]["level"] == 1
    assert ev["truth"]["n_alpha_g_per_rad"] == pytest.approx(61.25 / 9.80665, rel=1e-12)
    assert ev["truth"]["cap"] == pytest.approx(4.0 / (61.25 / 9.80665), rel=1e-12)
    fit = ev["fit"]
    assert fit["truth"]["within_envelopes"] and fit["truth"]["cost_J"] > 0
    assert fit["median"] is not None and fit["runs_within_envelopes_fraction"] is not None


def test_given_n_alpha_overrides_airspeed(tmp_path):
    # n/alpha 2.0 g/rad is under the Category C Level 1 floor of 2.7 but over Level 2's 1.7
    # (MIL-F-8785C Fig. 3), CAP = 4 / 2 = 2: every judged run is CAP Level 2.
    fc = {**F14_CONDITION, "n_alpha_g_per_rad": 2.0}
    with _hand_made_store(tmp_path, flight_condition=fc) as store:
        (ev,) = fq.evaluate_study(store)
    assert ev["n_alpha_source"] == "flight_condition"
    assert ev["judged"] == 5
    assert ev["criteria_fractions"]["cap"]["2"] == pytest.approx(5 / 6, abs=1e-15)
    assert ev["truth"]["level"] == 2 and ev["truth"]["cap"] == pytest.approx(2.0, rel=1e-12)


def test_missing_flight_condition_is_skipped_with_a_reason(tmp_path):
    with _hand_made_store(tmp_path, flight_condition=None, plant=False) as store:
        (ev,) = fq.evaluate_study(store)
        assert "no flight condition" in ev["skipped"]
        assert "level_fractions" not in ev
        assert "no plant response stored" in ev["fit"]["skipped"]
        paths = fq_plots.write_fq_plots(store, tmp_path / "plots", [ev])
        page = write_html(store, tmp_path / "html", evaluation=[ev], plots=[]).read_text()
    assert len(paths) == 4 and all(p.stat().st_size > 0 for p in paths)  # PNG only
    assert "No case could be judged" in page and "no flight condition" in page


def test_category_missing_is_skipped(tmp_path):
    fc = {**F14_CONDITION, "category": None}
    with _hand_made_store(tmp_path, flight_condition=fc) as store:
        (ev,) = fq.evaluate_study(store)
    assert "category" in ev["skipped"]


@pytest.mark.parametrize("change", [{"zeta": float("nan")}, {"tau_s": None}])
def test_unjudgeable_loes_gives_a_reason_not_an_exception(change):
    params = {"zeta": 0.7, "omega_rad_s": 2.0, "tau_s": 0.05, "inv_t_theta2_rad_s": 1.0}
    result = fq.judge({**params, **change}, F14_CONDITION)
    assert result["level"] is None and result["reason"]


@pytest.mark.parametrize(("change", "reason"), [
    ({"zeta": -0.1}, "unstable"), ({"inv_t_theta2_rad_s": 0.0}, "non_minimum_phase"),
    ({"omega_rad_s": None, "zeta": None, "a0": -1.0}, "unstable")])
def test_unstable_or_non_minimum_phase_loes_is_level_4_with_a_fixed_reason(change, reason):
    params = {"zeta": 0.7, "omega_rad_s": 2.0, "tau_s": 0.05, "inv_t_theta2_rad_s": 1.0}
    result = fq.judge({**params, **change}, F14_CONDITION)
    assert result["level"] == 4 and result["reason"] == reason
    json.dumps(result, allow_nan=False)


def test_category_c_without_class_is_skipped_and_says_so(tmp_path):
    fc = {k: v for k, v in F14_CONDITION.items() if k != "class"}
    with _hand_made_store(tmp_path, flight_condition=fc) as store:
        (ev,) = fq.evaluate_study(store)
    assert "flight_condition.class" in ev["skipped"] and "level_fractions" not in ev


def test_report_blocks_render_to_html(tmp_path):
    # the summary blocks go through the template: title dropped (the page has its own), spans
    # styled, text escaped (autoescape), a missing plot shown by its alt text, never linked
    summary = [Heading(1, "Title"),
               Paragraph(spans("Some ", strong("bold"), " and ", code("code"), " <b>x</b>")),
               Bullets(["item one", "item two"]), Table(["a", "b"], [["1", "<2>"]]),
               Image("nothere.png", "missing plot")]
    with _hand_made_store(tmp_path) as store:
        page = write_html(store, tmp_path / "html", summary=summary, plots=[]).read_text()
    out = page.split("<h2>Summary</h2>", 1)[1]
    assert "Title" not in out
    assert "<strong>bold</strong>" in out and "<code>code</code>" in out
    assert "&lt;b&gt;x&lt;/b&gt;" in out and "<b>" not in out
    assert out.count("<li>") == 2 and "<table>" in out and "&lt;2&gt;" in out
    assert "<img" not in out and "missing plot" in out


def test_write_html_refuses_markdown_text(tmp_path):
    with _hand_made_store(tmp_path) as store, pytest.raises(TypeError, match="report blocks"):
        write_html(store, tmp_path / "html", summary="# Markdown\n", plots=[])


# --- a small real study: F-14, Table 2 (both inputs, both methods, noise 0-30 %) -------------
SEEDS = 8


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A Table 2 study with SEEDS runs per case, its report, evaluation and HTML page."""
    out = tmp_path_factory.mktemp("table2")
    sc = scenario.load(ROOT / "scenarios" / "table2.toml")
    store = harness.open_store(sc, out, resume=False, fresh=True)
    times = {}
    with store:
        harness.run_study(sc, SEEDS, store)
        doc = result_document(store)
        report.write_report(store, out, doc)
        t0 = time.perf_counter()
        evaluation = fq.evaluate_study(store)
        times["evaluate_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        page = write_html(store, out, doc, report.report_blocks(store, doc), evaluation)
        times["html_s"] = time.perf_counter() - t0
    return {"out": out, "doc": doc, "evaluation": evaluation, "html": page, "times": times}


def _by(evaluation):
    return {(ev["params"]["excitation"], ev["params"]["noise.level"],
             ev["params"]["identify.method"]): ev for ev in evaluation}


def test_f14_flight_condition_is_category_c_at_61_mps(study):
    json.dumps(study["evaluation"], allow_nan=False)
    for ev in study["evaluation"]:
        fc = ev["flight_condition"]
        assert fc["category"] == "C" and fc["airspeed_m_s"] == 61.25
        # the airframe's n/alpha from models/f14.toml (MIL-F-8785C 6.2, -V Z_alpha / g)
        assert fc["n_alpha_g_per_rad"] == 2.773 and ev["n_alpha_source"] == "flight_condition"


def test_f14_truth_loes_is_level_1(study):
    # The seed paper's flight-test verdict is Level 1; the MIL-STD truth LOES gives it on every
    # criterion (zeta 0.61, CAP 0.32 with n/alpha 3.2 g/rad, tau 47 ms, MIL-F-8785C Fig. 3 C).
    for ev in study["evaluation"]:
        assert ev["truth"]["level"] == 1
        assert ev["truth"]["criteria"] == {"damping": 1, "cap": 1, "time_delay": 1}
        assert ev["truth_complex_ls"]["level"] == 1
        assert ev["fit"]["truth"]["within_envelopes"]
        assert ev["fit"]["truth"]["cost_J"] == pytest.approx(ev["fit"]["truth_cost_J"], rel=1e-9)


@pytest.mark.parametrize("excitation", ["3211", "sweep"])
def test_f14_identified_loes_is_level_1(study, excitation):
    by = _by(study["evaluation"])
    # noise-free: every run of both methods is Level 1, and the LOES is inside the envelopes
    for method in ("czt-eem-oem", "fft-ls"):
        ev = by[(excitation, 0.0, method)]
        assert ev["level_fractions"]["1"] == 1.0, method
        assert ev["median"]["verdict"]["level"] == 1
        assert ev["fit"]["median"]["within_envelopes"]
    # the paper's method: the median LOES is Level 1 at every noise level up to 30 %
    for noise in (0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30):
        ev = by[(excitation, noise, "czt-eem-oem")]
        assert ev["median"]["verdict"]["level"] == 1, noise
        assert ev["fit"]["median"]["within_envelopes"], noise


def test_f14_cap_is_judged_with_the_airframes_n_alpha(study):
    # CAP is an airframe property judged with the flight condition's n/alpha (2.773 g/rad, the
    # same for every run), not each noisy fit's own V / (g T_theta2): before, 3-2-1-1 runs whose
    # 1/T_theta2 scattered low left Level 1 through the n/alpha floor of MIL-F-8785C Fig. 3 alone
    for ev in study["evaluation"]:
        if ev["median"]["verdict"] is not None:
            assert ev["median"]["verdict"]["n_alpha_g_per_rad"] == 2.773
    ev = _by(study["evaluation"])[("3211", 0.30, "czt-eem-oem")]
    # the paper's method at 30 %: omega scatters by about 2 %, so CAP stays Level 1 in every run
    for criterion in ("damping", "cap", "time_delay"):
        assert ev["criteria_fractions"][criterion]["1"] == 1.0, criterion
    assert ev["level_fractions"]["1"] == 1.0


def test_fit_cost_agrees_with_the_harness(study):
    # noise-free: every run fits the same clean record, so the median LOES is each run's LOES
    # and its J is the harness's fit_cost_J (same formula, MIL-STD-1797A Appendix A)
    by_label = {c["label"]: c for c in study["doc"]["cases"]}
    with Store.open_existing(study["out"]) as store:
        for ev in study["evaluation"]:
            if ev["params"]["noise.level"] == 0.0:
                run = store.runs(ev["case_index"])[0]
                assert ev["fit"]["median"]["cost_J"] == pytest.approx(
                    run["extra"]["fit_cost_J"], rel=1e-6)
                ratio = by_label[ev["label"]]["fit_cost_ratio_median"]
                assert ev["fit"]["median"]["cost_J"] / ev["fit"]["truth_cost_J"] == \
                    pytest.approx(ratio, rel=1e-6)


def test_plots_are_written_and_reproducible(study, tmp_path):
    # the quietest and the noisiest cases only: the same code paths, half the drawing time
    some = [ev for ev in study["evaluation"] if ev["params"]["noise.level"] in (0.0, 0.3)]
    with Store.open_existing(study["out"]) as store, figure_formats(FORMATS):
        first = fq_plots.write_fq_plots(store, tmp_path / "a", some)
        second = fq_plots.write_fq_plots(store, tmp_path / "b", some)
    names = [p.name for p in first]
    assert names == [f"{n}.{ext}" for n in fq_plots.PLOT_NAMES for ext in ("png", "svg")]
    for a, b in zip(first, second, strict=True):
        assert a.stat().st_size > 10_000
        if a.suffix == ".svg":
            assert a.read_bytes() == b.read_bytes(), a.name
            assert b"<dc:date>" not in a.read_bytes()
        else:
            assert a.read_bytes()[:8] == PNG_SIGNATURE


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def test_markdown_and_html_say_the_same(study):
    # table2.md is the Markdown of the report blocks, and every heading, paragraph, list item,
    # table row and plot caption of those blocks is in the page's text
    with Store.open_existing(study["out"]) as store:
        blocks = report.report_blocks(store, study["doc"])
    assert (study["out"] / "table2.md").read_text() == to_markdown(blocks)
    parser = _Text()
    parser.feed(study["html"].read_text(encoding="utf-8"))
    page = " ".join("".join(parser.text).split())
    texts = []
    for b in blocks[1:]:
        if isinstance(b, (Heading, Paragraph)):
            texts.append("".join(s.text for s in b.text))
        elif isinstance(b, Bullets):
            texts += ["".join(s.text for s in item) for item in b.items]
        elif isinstance(b, Table):
            texts += ["".join(row) for row in b.rows]
        elif isinstance(b, Image):
            texts.append(b.alt)
    assert len(texts) > 30
    for text in texts:
        assert " ".join(text.split()) in page, text


class _Text(HTMLParser):
    def __init__(self):
        super().__init__()
        self.text: list[str] = []

    def handle_data(self, data):
        self.text.append(data)


def test_html_is_self_contained(study):
    page = study["html"].read_text(encoding="utf-8")
    parser = _Tags()
    parser.feed(page)
    tags = [t for t, _ in parser.tags]
    images = [a for t, a in parser.tags if t == "img"]
    # 4 flying-qualities plots + the report's time histories, Bode (via table2.md) and league
    assert len(images) == 7
    for attrs in images:
        assert attrs["alt"].strip()
        assert attrs["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(attrs["src"].split(",", 1)[1])[:8] == PNG_SIGNATURE
    assert tags.count("table") >= 4  # cases, flying qualities, and table2.md's two tables
    assert "script" not in tags and "link" not in tags and "iframe" not in tags
    assert "http://" not in page and "https://" not in page and "url(" not in page
    assert "Flying qualities" in page and "Seed paper Table 2" in page


# --- a real browser --------------------------------------------------------------------------
_CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")  # module scope, so it is set up before the study fixture
def chromium() -> str:
    """The chromium executable; skip without it, except under CI (CI=true), where it fails."""
    exe = shutil.which("chromium")
    if exe is None:
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail("CI is set but `chromium` is not on PATH: install the Debian package "
                        "`chromium` in the CI image (apt-get install -y chromium)")
        pytest.skip("`chromium` not on PATH (apt-get install -y chromium); CI must have it")
    return exe


def _browser(exe, tmp_path, *args):
    cmd = [exe, *_CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=True)


@pytest.mark.slow
def test_report_renders_in_headless_chromium(chromium, study, tmp_path):
    import matplotlib.image

    exe = chromium
    url = study["html"].resolve().as_uri()
    shot = tmp_path / "report.png"
    _browser(exe, tmp_path, f"--screenshot={shot}", "--window-size=1200,3000", url)
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[:2] == (3000, 1200)
    assert float(pixels.std()) > 0.05  # blank (one colour) would be 0
    not_white = float(np.mean(pixels.min(axis=-1) < 0.9))
    assert not_white > 0.05, f"only {not_white:.1%} of the screenshot is not white"
    dom = _browser(exe, tmp_path, "--dump-dom", url).stdout
    assert dom.count("<table") >= 4 and dom.count("<img") == 7  # with the league plot
    assert "Flying qualities (MIL-STD-1797A 4.2.1.2)" in dom
    assert "czt-eem-oem" in dom and "fft-ls" in dom
