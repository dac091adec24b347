"""bench.tools.perf: every registered identifier is timed on the perf record, and the table
states each method's target and whether its median meets it."""

from __future__ import annotations

from bench.identify import REGISTRY
from bench.tools import perf


def _result(identify):
    table2 = {"identifications": 1, "seeds": 1, "serial_s": 1.0, "parallel2_s": 1.0,
              "ids_per_s_serial": 1.0, "ids_per_s_parallel2": 1.0, "parallel_efficiency": 0.5,
              "store_overhead": 0.0}
    return {"identify": identify, "table2": table2,
            "resume": {"resume_90pct_done_s": 0.0, "full_s": 0.0}}


def test_every_registered_identifier_is_timed():
    timed = perf._identify_ms(2)
    assert set(timed) == set(REGISTRY) | {perf.BATCHED}  # and czt-eem-oem batched
    assert set(perf.IDENTIFY_TARGETS_MS) <= set(REGISTRY) | {perf.BATCHED}
    assert all(d["median_ms"] > 0 and d["runs"] == 2 for d in timed.values())
    # the shipped methods' covariance is timed within the same runs: a share of their time
    for name in ("czt-eem-oem", "time-oe", "fft-ls", "cifer-mil"):
        assert 0.0 < timed[name]["covariance_share"] < 1.0, (name, timed[name])


def test_targets_in_the_table():
    identify = {"czt-eem-oem": {"median_ms": 1.4, "p90_ms": 2.0, "runs": 3},
                "cifer-mil": {"median_ms": 5.1, "p90_ms": 6.0, "runs": 3},
                "time-oe": {"median_ms": 20.0, "p90_ms": 30.0, "runs": 3},
                "fft-ls": {"median_ms": 1.0, "p90_ms": 1.0, "runs": 3}}
    md = perf._markdown(_result(identify))
    assert "| czt-eem-oem | 1.40 | 2.00 | 3 | <= 1.5 ms median: met |" in md
    assert "| cifer-mil | 5.10 | 6.00 | 3 | <= 5 ms median: NOT met |" in md
    assert "| time-oe | 20.00 | 30.00 | 3 | <= 20 ms median: met |" in md  # the limit itself
    assert "| fft-ls | 1.00 | 1.00 | 3 | none |" in md


def test_covariance_share_in_the_table():
    identify = {"czt-eem-oem": {"median_ms": 2.0, "p90_ms": 3.0, "runs": 3,
                                "covariance_share": 0.25, "covariance_ms_mean": 0.5}}
    md = perf._markdown(_result(identify))
    assert "| czt-eem-oem | 0.50 | 25% |" in md


def test_watch_section_states_each_target():
    w = {"rate_hz": 50.0, "updates": 60, "samples": 1500, "level_draws": 200,
         "update_cpu_median_ms": 8.7, "update_median_ms": 20.4, "update_p90_ms": 28.1,
         "sample_median_us": 61.0, "realtime_factor_cpu": 45.9, "realtime_factor": 19.5}
    md = "\n".join(perf._watch_lines(w))
    assert "| 8.70 | <= 10: met |" in md
    assert "| per sample, median wall us | 61.0 | <= 50: NOT met |" in md
    assert "| 45.9x | >= 30: met |" in md
    assert perf._watch_lines(None) == []
