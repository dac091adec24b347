"""bench.study.progress: phase lines with a time estimate, and a wall time split by phase."""

from __future__ import annotations

import io

import pytest

from bench.study.progress import PhaseClock, split_runs


class _Clock:
    """A clock the test advances by hand."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_phases_add_up_to_the_wall_time_with_an_estimate_of_what_is_left():
    tick, out = _Clock(), io.StringIO()
    clock = PhaseClock(stream=out, clock=tick, every_s=0.0, show=True)
    tick.now += 0.5                       # loading, before any phase
    with clock.phase("truth", total=4, unit="case") as step:
        for _ in range(4):
            tick.now += 2.0
            step()
    clock.add("identification", 3.0)
    tick.now += 3.0
    lines = out.getvalue().splitlines()
    assert lines[0] == "truth: 0/4 cases"
    # after one case of 2 s, three are left: about 6 s
    assert lines[1] == "truth: 1/4 cases, 2.0 s, about 6 s left"
    assert lines[-1] == "truth: 4/4 cases, 8.0 s"
    assert clock.done_line() == "done in 11.5 s (truth 8.0 s, identification 3.0 s, other 0.5 s)"


def test_progress_lines_are_throttled_but_the_last_always_shows():
    tick, out = _Clock(), io.StringIO()
    clock = PhaseClock(stream=out, clock=tick, every_s=1.0, show=True)
    with clock.phase("report", total=10) as step:
        for _ in range(10):
            tick.now += 0.3
            step()
    lines = out.getvalue().splitlines()
    assert lines[-1] == "report: 10/10 steps, 3.0 s"
    assert len(lines) == 1 + 2 + 1          # the start, one line a second, the end


def test_no_progress_lines_off_a_terminal():
    out = io.StringIO()  # not a terminal: stderr keeps one line per error
    with PhaseClock(stream=out).phase("truth", total=2) as step:
        step()
        step()
    assert out.getvalue() == ""


def test_run_phase_split_by_the_workers_own_times():
    rows = [{"seconds": 0.1, "extra": {"simulate_seconds": 0.3}},
            {"seconds": 0.1, "extra": {}}]
    split = split_runs(rows, 10.0)
    assert split["simulation"] == pytest.approx(6.0) and split["identification"] == \
        pytest.approx(4.0)
    assert split_runs([], 2.0) == {"simulation": 0.0, "identification": 2.0}
