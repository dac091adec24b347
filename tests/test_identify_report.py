"""``identify --report`` as a page: rendered tables and embedded images (a real browser), a unit
on every axis of every figure, the level probabilities and the record's provenance in
``identify.md``, ``.html`` and ``.json`` alike, and the console printing them in order on stdout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from bench.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ["identify", str(ROOT / "examples" / "f16_3211.csv"), "--time", "time_s", "--input",
           "stick", "--output", "q_deg_s", "--output-unit", "deg/s", "--hold", "zoh",
           "--category", "A", "--airspeed", "205.8"]
# a unit in parentheses at the end of an axis label: "time (s)", "gain (dB)", "q (rad/s)"
UNIT_WORDS = ("s", "dB", "deg", "rad/s", "rad/s^2", "rad", "g", "m/s^2", "the file's unit")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    labels: list[tuple[str, str, str]] = []
    import bench.report.flight as flight

    real = flight.save_figure

    def reading(fig, out_dir, name, **kw):  # every axis label, read before the figure is saved
        for ax in fig.axes:
            labels.extend([(name, "x", ax.get_xlabel()), (name, "y", ax.get_ylabel())])
        return real(fig, out_dir, name, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(flight, "save_figure", reading)
    try:
        assert main([*EXAMPLE, "--report", str(out)]) == 0
    finally:
        mp.undo()
    return {"dir": out, "labels": labels,
            "md": (out / "identify.md").read_text(), "html": (out / "identify.html").read_text(),
            "json": json.loads((out / "identify.json").read_text())}


def test_every_axis_of_every_figure_has_a_unit(report):
    labels = report["labels"]
    assert {name for name, _, _ in labels} == {"identify_time", "identify_bode"}
    for name in ("identify_time", "identify_bode"):  # panels share x, labelled at the bottom
        assert any(n == name and w == "x" and text for n, w, text in labels), name
    for name, which, text in labels:
        if which == "x" and not text:
            continue
        assert text.endswith(")") and "(" in text, (name, which, text)
        unit = text[text.rindex("(") + 1:-1]
        assert unit in UNIT_WORDS, (name, which, text)
    assert ("identify_time", "y", "q_deg_s (rad/s)") in labels  # converted by --output-unit


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def test_html_is_a_rendered_page_not_markdown_in_pre(report):
    page = report["html"]
    parser = _Tags()
    parser.feed(page)
    tags = [t for t, _ in parser.tags]
    assert "pre" not in tags
    assert "|---" not in page and "](identify" not in page and "\n## " not in page
    assert tags.count("table") == 2  # the estimate and the level probabilities
    images = [a for t, a in parser.tags if t == "img"]
    assert len(images) == 2 and all(a["src"].startswith("data:image/png;base64,")
                                     for a in images)
    assert "script" not in tags and "http://" not in page and "https://" not in page


def test_level_probabilities_and_provenance_in_md_html_and_json(report):
    lu = report["json"]["verdict"]["level_uncertainty"]
    probs = lu["probabilities"]
    assert set(probs) >= {"damping", "cap", "time_delay", "overall"}
    source = report["json"]["data"]["source"]
    assert source["channels"]["output"]["unit"] == "deg/s"
    for text in (report["md"], report["html"]):
        assert "Level probabilities" in text and "Level 4 is worse than Level 3" in text
        for criterion, p in probs.items():
            row = f"{criterion}"
            assert row in text
            assert f"{p['1']:.1%}" in text
        assert "unit deg/s (given) converted to rad/s" in text
        assert "Window: 0 to 29.9688 s" in text


def test_console_prints_record_estimate_levels_and_warnings_in_order_on_stdout(capsys):
    assert main(EXAMPLE) == 0
    out, err = capsys.readouterr()
    assert "Level probabilities" not in err and err.strip() == ""
    marks = ["record:", "unit deg/s (given) converted to rad/s", "method czt-eem-oem",
             "zeta", "fit quality", "(MIL-F-8785C numbers) category A", "Level probabilities",
             "overall      Level", "Level 4 is worse than Level 3", "\nwarning: "]
    # the verdict states its conflicts in its first lines; the record's warnings come last
    where = [out.index(m) for m in marks[:-1]] + [out.rindex(marks[-1])]
    assert where == sorted(where), list(zip(marks, where, strict=True))


@pytest.mark.slow
def test_identify_html_in_headless_chromium(report, tmp_path):
    exe = shutil.which("chromium")
    if exe is None:
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail("CI is set but `chromium` is not on PATH (apt-get install -y chromium)")
        pytest.skip("`chromium` not on PATH (apt-get install -y chromium)")
    # the page itself has no script; a copy with one reports each image's decoded size
    probe = tmp_path / "probe.html"
    probe.write_text(report["html"].replace(
        "</body>", "<script>window.addEventListener('load', () => { document.body.setAttribute("
        "'data-images', Array.from(document.images).map(i => i.complete ? i.naturalWidth : -1)"
        ".join(',')); });</script></body>"))
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000"]
    dom = subprocess.run([exe, *flags, "--dump-dom", probe.as_uri()], capture_output=True,
                         text=True, timeout=180, check=True).stdout
    widths = [int(w) for w in dom.split('data-images="', 1)[1].split('"', 1)[0].split(",")]
    assert len(widths) == 2 and min(widths) > 100, widths  # both PNGs decoded
    assert dom.count("<table") == 2 and "<td" in dom and "|---|" not in dom
    assert "<th>Level 4</th>" in dom or "Level 4</th>" in dom
