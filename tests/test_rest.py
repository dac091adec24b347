"""Records not at rest (bench/rest.py, issue 23): the study report's column, tune's, and the F-16
3-2-1-1 on a record long enough to end at rest against cifer-mil's own fit to the exact
response."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from bench import identify, loes, scenario
from bench.cli import main
from bench.identify import cifer_mil
from bench.record import Record
from bench.report.labels import case_name
from bench.rest import end_of_record
from bench.study.prepare import prepare

ROOT = Path(__file__).resolve().parent.parent

# the F-14 LOES-like plant (models/f14_loes.toml) on a short record (ends mid-response) and a
# long one (ends at rest)
STUDY = """schema_version = 1
name = "rest"
seed = 1
seeds = 2
[plant]
model = "{model}"
[input]
kind = "3211"
pulse_s = 1.5
start_s = 1.0
[record]
rate_hz = 32.0
duration_s = 12.0
[noise]
level = 0.05
[identify]
method = "czt-eem-oem"
band_rad_s = [0.1, 10.0]
points = 100
[truth]
band_rad_s = [0.1, 10.0]
[matrix]
"record.duration_s" = [12.0, 40.0]
"""


@pytest.mark.slow
def test_the_study_report_shows_how_far_each_record_is_from_rest(tmp_path, capsys):
    path = tmp_path / "rest.toml"
    path.write_text(STUDY.format(model=ROOT / "models" / "f14_loes.toml"))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--workers", "1", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    short, long = (c["rest_at_end"] for c in doc["cases"])
    assert short["at_rest"] is False and long["at_rest"] is True
    assert short["end_value_fraction"] > 0.005 >= long["end_value_fraction"]
    summary = (out / "summary.md").read_text()
    assert "end y / slope % peak" in summary
    names = [case_name(c) for c in doc["cases"]]
    rows = [next(line for line in summary.splitlines() if line.startswith(f"| {n} |"))
            for n in names]
    assert " *" in rows[0] and " *" not in rows[1]


@pytest.mark.slow
def test_cifer_mil_on_an_f16_record_at_rest_is_its_fit_to_the_exact_response():
    """F-16 3-2-1-1 (scenarios/f16_3211.toml, noise-free) on 30 s and 300 s: the 300 s record
    ends at rest and cifer-mil lands within 3 % (zeta, omega) and 3 ms (tau) of its own fit to
    the plant's exact (measured small-signal) response on its grid; the 30 s record does not end
    at rest (q at its end 1.6 % of its peak)."""
    text = (ROOT / "scenarios" / "f16_3211.toml").read_text()
    found = {}
    for duration in (30.0, 300.0):
        sc = scenario.loads(text.replace("duration_s = 30.0", f"duration_s = {duration}"),
                            ROOT / "scenarios" / "f16_rest.toml")
        case = dataclasses.replace(sc.cases[0],
                                   identify={**sc.cases[0].identify, "method": "cifer-mil"})
        prep = prepare(case, sc.base_dir)
        rec = Record(prep.time_s, prep.clean.inputs, prep.clean.outputs, prep.clean.hold)
        est = identify.get("cifer-mil")(rec, case.settings)
        band = case.settings.band_rad_s
        w = cifer_mil.log_frequencies(band, cifer_mil._setting(case.settings, "fit_points"))
        sol, _ = cifer_mil.fit_response(w, prep.plant.frequency_response(w), np.ones_like(w),
                                        band, case.settings.tau_max_s)
        own = {**loes.derived(sol.x), "tau_s": float(sol.x[4])}
        found[duration] = (end_of_record(prep.time_s, prep.clean.outputs, band[0]), est, own)
    rest30, _, _ = found[30.0]
    rest300, est, own = found[300.0]
    assert rest30["at_rest"] is False and rest300["at_rest"] is True
    assert est.converged
    for key in ("zeta", "omega_rad_s"):
        assert abs(est.params[key] / own[key] - 1) <= 0.03, (key, est.params[key], own[key])
    assert abs(est.params["tau_s"] - own["tau_s"]) <= 0.003
