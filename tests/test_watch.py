"""The watch loop, its stop rule, bad samples and the command's options."""

import io
import json
import math

import numpy as np
import pytest

from bench import cli, loes
from bench.errors import BenchError
from bench.identify import czt_eem_oem
from bench.identify.base import Settings
from bench.score import boundaries as bd
from bench.stream import stop
from bench.stream.watch import MaxClock, RealClock, csv_samples, record_samples, watch
from tests.conftest import sidpac_csv
from tests.test_streaming import _loes_record

SETTINGS = Settings(band_rad_s=(0.3, 12.0), points=80, end_terms="auto")
CONTRACT_KEYS = {"t_s", "estimate", "std_error", "level", "level_probabilities", "enough",
                 "reason"}


def test_default_targets_are_the_narrowest_level_bands_over_the_95_percent_width():
    t = stop.default_targets("A")
    # Table IV Category A: 0.15 0.25 0.35 1.30 2.00 -> narrowest band 0.10
    assert t["zeta"] == (pytest.approx(0.10 / (2 * stop.Z95)), False)
    # 3.5.3: 0.10 0.20 0.25 s -> 0.05 s
    assert t["tau_s"] == (pytest.approx(0.05 / (2 * stop.Z95)), False)
    caps = sorted({bd.CAP["A"][lv][k].value for lv in (1, 2, 3) for k in ("cap_min", "cap_max")}
                  - {math.inf})
    ratio = min(b / a for a, b in zip(caps, caps[1:], strict=False))
    assert t["omega_rad_s"] == (pytest.approx(math.log(ratio) / 2 / (2 * stop.Z95)), True)


def test_stop_rule_needs_targets_level_and_stability():
    rule = stop.StopRule({"zeta": (0.05, False), "omega_rad_s": (0.1, True)}, 0.9, 3)
    est, se = {"zeta": 0.6, "omega_rad_s": 2.0}, {"zeta": 0.04, "omega_rad_s": 0.1}
    assert rule.judge(None, None).reason == "no estimate yet"
    d = rule.judge(est, {"zeta": 0.06, "omega_rad_s": 0.1}, 1, 0.99)
    assert not d.enough and d.reason == "se zeta 0.06 > 0.05"
    d = rule.judge(est, se, 1, 0.5)
    assert not d.enough and "probability 0.50 < 0.90" in d.reason
    d = rule.judge(est, se, 1, 0.95)   # the third update in a row at the same estimate
    assert d.enough and d.reason.endswith("stable over the last 3 updates")
    rule = stop.StopRule({"zeta": (0.05, False)}, None, 3)
    assert rule.judge(est, se).reason == "stable over 1 of 3 updates"
    assert rule.judge({"zeta": 0.7}, se).reason == "stable over 2 of 3 updates"
    d = rule.judge(est, se)             # moved 0.1 > 1 se (0.04) within the last 3
    assert not d.enough and "zeta moved by more than 1 se" in d.reason
    assert not rule.judge(est, se).enough   # 0.7 still within the last 3
    d = rule.judge(est, se)
    assert d.enough and d.reason == "se zeta 0.04 <= 0.05; stable over the last 3 updates"
    assert rule.judge({"zeta": math.nan, "omega_rad_s": 2.0}, se).reason.startswith(
        "no finite zeta")


@pytest.mark.parametrize("text, rule", [("zeta", "give QTY=SE"), ("speed=1", "give QTY=SE"),
                                         ("zeta=-1", "positive number"),
                                         ("zeta=x%", "positive number")])
def test_targets_are_validated(text, rule):
    with pytest.raises(BenchError, match=rule):
        stop.parse_target(text)
    assert stop.parse_target("omega_rad_s=5%") == ("omega_rad_s", 0.05, True)


def test_watch_replays_a_record_and_ends_at_the_batch_estimate():
    rec = _loes_record()
    updates, loop, stopped = watch(record_samples(rec), SETTINGS, rec.hold, every_s=0.5,
                                   clock=MaxClock())
    assert not stopped and updates[-1].final
    assert len(updates) == len(rec.time_s) // 25 + 1       # one a 0.5 s at 50 Hz, and the end
    assert [u.t_s for u in updates[:2]] == pytest.approx([rec.time_s[24], rec.time_s[49]])
    assert set(updates[-1].to_dict()) == CONTRACT_KEYS
    batch = czt_eem_oem.identify(rec, SETTINGS)
    for k, v in batch.params.items():
        tol = max(1e-6 * abs(v), 1e-3 * batch.std_error[k])
        assert abs(updates[-1].estimate[k] - v) <= tol, k


def test_watch_levels_and_their_probabilities_per_update():
    rec = _loes_record(duration_s=12.0)
    fc = {"category": "A", "class": None, "n_alpha_g_per_rad": 20.0, "airspeed_m_s": None}
    rule = stop.StopRule(level_probability=0.95)
    updates, loop, _ = watch(record_samples(rec), SETTINGS, rec.hold, every_s=2.0,
                             flight_condition=fc, rule=rule, draws=50)
    judged = [u for u in updates if u.level is not None]
    assert judged, [u.reason for u in updates]
    for u in judged:
        probs = u.level_probabilities["overall"]
        assert sum(probs.values()) == pytest.approx(1.0)
        assert all(round(p * 50) == p * 50 for p in probs.values())   # 50 draws


def test_real_clock_waits_for_record_time_over_speed():
    now, slept = [100.0], []

    def sleep(s):
        slept.append(s)
        now[0] += s

    clock = RealClock(4.0, sleep=sleep, now=lambda: now[0])
    clock.wait_until(10.0)          # the first sample sets the origin
    clock.wait_until(12.0)
    now[0] += 1.0                   # the computation took longer than the step: no wait
    clock.wait_until(12.2)
    assert slept == pytest.approx([0.5])


def _csv(rows):
    return ["time,u,q"] + [",".join(str(v) for v in r) for r in rows]


def test_bad_samples_are_reported_and_the_stream_goes_on_or_stops():
    rec = _loes_record(duration_s=6.0)
    rows = [list(r) for r in zip(rec.time_s, rec.inputs, rec.outputs, strict=True)]
    lines = []
    back = rows[:100] + [rows[50]] + rows[100:]          # a repeated line: dropped
    updates, loop, stopped = watch(csv_samples(_csv(back), "time", "u", "q"), SETTINGS, "zoh",
                                   report=lines.append)
    assert not stopped and loop.ident.count == len(rows)
    assert len(lines) == 1 and "time at or before the previous sample's" in lines[0]
    for bad, what in ((rows[:120] + [[rows[120][0], "nan", 0.0]] + rows[121:], "not a finite"),
                      (rows[:120] + rows[125:], "a gap of 0.12 s after 2.38 s")):
        lines = []
        updates, loop, stopped = watch(csv_samples(_csv(bad), "time", "u", "q"), SETTINGS,
                                       "zoh", report=lines.append)
        assert stopped and loop.ident.count == 120 and updates[-1].final
        assert len(lines) == 1 and what in lines[0] and "stops here" in lines[0]


def test_csv_header_without_the_columns_is_refused():
    with pytest.raises(BenchError, match="--output 'q': no such column"):
        list(csv_samples(["time,u,r", "0,1,2"], "time", "u", "q"))


def _stdin_csv(monkeypatch, rec):
    text = "\n".join(_csv(zip(rec.time_s, rec.inputs, rec.outputs, strict=True))) + "\n"
    monkeypatch.setattr("sys.stdin", io.StringIO(text))


def test_watch_command_reads_stdin_and_writes_json_lines(monkeypatch, capsys):
    rec = _loes_record(duration_s=8.0)
    _stdin_csv(monkeypatch, rec)
    code = cli.main(["watch", "-", "--time", "time", "--input", "u", "--output", "q",
                     "--hold", "zoh", "--band", "0.3", "12", "--points", "60", "--every", "1",
                     "--speed", "max", "--json", "-", "--category", "A", "--n-alpha", "20",
                     "--draws", "40"])
    out, err = capsys.readouterr()
    docs = [json.loads(line) for line in out.splitlines()]
    assert code == 0 and len(docs) == 9 and all(set(d) == CONTRACT_KEYS for d in docs)
    assert docs[-1]["t_s"] == pytest.approx(rec.time_s[-1])
    assert err.startswith("watch: ")
    est = docs[-1]["estimate"]
    truth = loes.as_dict(loes.from_modal(0.6, 3.0, 1.2, 0.08))
    assert abs(est["omega_rad_s"] - truth["omega_rad_s"]) < 5 * docs[-1]["std_error"][
        "omega_rad_s"]


@pytest.mark.parametrize("extra, message", [
    (["--speed", "0"], "--speed: must be a positive number, got 0.0"),
    (["--speed", "fast"], "--speed: give a positive number or max, got 'fast'"),
    (["--every", "-1"], "--every: must be a positive number"),
    (["--draws", "5"], "--draws: at least 10 draws, got 5"),
    (["--stable", "0"], "--stable: must be a positive whole number"),
    (["--target", "zeta"], "--target zeta: give QTY=SE"),
    (["--level-probability", "1.5", "--category", "A", "--n-alpha", "5"],
     "--level-probability: must be between 0 and 1"),
    (["--level-probability", "0.9"], "--level-probability: the Level needs a flight"),
    (["--category", "A"], "--category: the Level needs n/alpha"),
    (["--method", "fft-ls"], "identifies finished records only"),
    (["--form", "q+nz"], "streaming fits the form 'q' only"),
    (["--report", "x"], "--report: not for watch"),
])
def test_watch_options_are_validated_in_one_line(monkeypatch, capsys, extra, message):
    monkeypatch.setattr("sys.stdin", io.StringIO("time,u,q\n"))
    code = cli.main(["watch", "-", "--time", "time", "--input", "u", "--output", "q", *extra])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_watch_on_the_sidpac_record_ends_at_identify(capsys):
    common = [str(sidpac_csv()), "--time", "time_s", "--input", "stick", "--output",
              "q_measured", "--band", "0.126", "6.28", "--points", "50", "--json", "-"]
    assert cli.main(["identify", *common]) == 0
    batch = json.loads(capsys.readouterr().out)
    assert cli.main(["watch", *common, "--speed", "max", "--every", "10"]) == 0
    last = json.loads(capsys.readouterr().out.splitlines()[-1])
    for k, v in batch["estimate"].items():
        assert abs(last["estimate"][k] - v) <= max(1e-6 * abs(v),
                                                   1e-3 * batch["std_error"][k]), k
    np.testing.assert_allclose([last["std_error"][k] for k in batch["std_error"]],
                               list(batch["std_error"].values()), rtol=1e-6)


def test_timing_counts_every_update_and_sample():
    from bench.stream.confidence import timing

    rec = _loes_record(duration_s=5.0)
    t = timing(rec, SETTINGS, every_s=0.5)
    assert t["samples"] == 250 and t["updates"] == 10 and not t["levels"]
    assert t["realtime_factor"] == pytest.approx(rec.duration_s / t["wall_s"])
    assert 0 < t["sample_median_us"] and 0 < t["update_cpu_median_ms"]


def test_time_to_confidence_counts_fired_and_never_and_coverage():
    from types import SimpleNamespace

    from bench.stream.confidence import COVERED, time_to_confidence

    clean = _loes_record(noise=0.0, duration_s=12.0)
    case = SimpleNamespace(noise={"level": 0.05}, record_key="synthetic")
    prep = SimpleNamespace(case=case, time_s=clean.time_s, clean=clean)
    loose = {q: (0.2, True) for q in COVERED}      # 20 % of each: fires within the record
    res = time_to_confidence(prep, SETTINGS, 3, 11, rule_factory=lambda: stop.StopRule(loose))
    assert res["runs"] == 3 and res["fired"] + res["never"] == 3 and res["fired"] >= 1
    assert all(0 < s <= clean.duration_s for s in res["seconds"])
    assert all(0.0 <= res["coverage"][q] <= 1.0 for q in COVERED)
    never = time_to_confidence(prep, SETTINGS, 2, 11, rule_factory=lambda: stop.StopRule(
        {"zeta": (1e-9, False)}))
    assert never["fired"] == 0 and never["never"] == 2 and never["coverage"]["zeta"] is None
    again = time_to_confidence(prep, SETTINGS, 3, 11, rule_factory=lambda: stop.StopRule(loose))
    assert again == res                             # seeded: the same numbers bit for bit


def test_coverage_at_end_is_a_share_of_the_runs():
    from types import SimpleNamespace

    from bench.stream.confidence import COVERED, coverage_at_end

    clean = _loes_record(noise=0.0, duration_s=12.0)
    prep = SimpleNamespace(case=SimpleNamespace(noise={"level": 0.05}, record_key="synthetic"),
                           time_s=clean.time_s, clean=clean)
    res = coverage_at_end(prep, SETTINGS, 4, 11)
    assert res["runs"] == 4
    assert all(res["coverage"][q] in (0.0, 0.25, 0.5, 0.75, 1.0) for q in COVERED)
