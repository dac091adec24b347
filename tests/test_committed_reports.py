"""The committed study reports (reports/*/fq.json, written by bench.score.fq): every judged case's
Level fractions, overall and per criterion, add up to 100 % of its runs (the 'no fit' share
included), and a case without fractions says why it was not judged."""

from __future__ import annotations

import json

import pytest

from bench.score import fq
from tests.conftest import ROOT

REPORTS = sorted((ROOT / "reports").glob("*/fq.json"))


def test_committed_reports_are_found():
    assert len(REPORTS) >= 5, [str(p) for p in REPORTS]


@pytest.mark.parametrize("path", REPORTS, ids=lambda p: p.parent.name)
def test_level_fractions_add_up_to_every_run(path):
    cases = json.loads(path.read_text())["cases"]
    for case in cases:
        if case.get("skipped"):
            assert "level_fractions" not in case and case["skipped"].strip(), case["case_index"]
            continue
        shares = [case["level_fractions"], *case["criteria_fractions"].values()]
        for share in shares:
            assert set(share) == set(fq.SHARES), (path.parent.name, case["case_index"])
            # fractions are k / runs: their sum is 1 to rounding (1e-9 covers 1000s of runs)
            assert sum(share.values()) == pytest.approx(1.0, abs=1e-9), (
                path.parent.name, case["case_index"], share)
        judged_plus_no_fit = case["judged"] + case["no_fit"]
        assert judged_plus_no_fit == case["runs"], (path.parent.name, case["case_index"])


@pytest.mark.parametrize("path", REPORTS, ids=lambda p: p.parent.name)
def test_every_level_names_its_document_and_section(path):
    """Issue #26: every Level of a committed fq.json carries its source and margin (reports
    written before bench/score/criteria.py have neither: regenerate them)."""
    for case in json.loads(path.read_text())["cases"]:
        if case.get("skipped"):
            continue
        verdicts = [case["truth"], case.get("truth_complex_ls"),
                    (case.get("median") or {}).get("verdict")]
        for v in (v for v in verdicts if v and v.get("level") is not None):
            assert v.get("source"), (path.parent.name, case["case_index"])
            assert "margin" in v, (path.parent.name, case["case_index"])
            for name, r in v["levels"].items():
                assert r["source"], (path.parent.name, name)
                if name in ("damping", "cap", "time_delay", "omega_t_theta2"):  # shipped
                    assert r["source"].split()[0] in ("MIL-F-8785C", "MIL-STD-1797A"), name
                assert "margin" in r, (path.parent.name, name)
