"""The pilot stepped in the JSBSim and FMU loops (bench.pilot.flown_by, issue 23): the loop is
the open-loop simulation when the pilot does nothing, holds attitude when it flies, and a run is
the same bit for bit wherever it runs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from bench import scenario
from bench.cli import main
from bench.errors import ScenarioError
from bench.inputs import make_input
from bench.pilot import DiscretePilot, Pilot, flown_by, resolve_gain
from bench.plants import build
from bench.study import harness
from bench.study.prepare import prepare
from bench.tools.fmu_build import build_fmu
from bench.turbulence import Turbulence

ROOT = Path(__file__).resolve().parent.parent
T = np.arange(320) / 32.0  # 10 s at 32 samples/s


@pytest.fixture(scope="module")
def f16(cache_dir):
    import tomllib

    table = tomllib.loads((ROOT / "models" / "f16.toml").read_text())
    return build(table, ROOT / "models", 32.0)


@pytest.fixture(scope="module")
def fmu():
    path = build_fmu()
    table = {"kind": "fmu", "path": str(path), "input": "stick", "output": "q",
             "gust_input": "w_g", "channels": ["nz", "alpha"],
             "flight_condition": {"airspeed_m_s": 200.0, "altitude_m": 3048.0}}
    return build(table, ROOT, 32.0)


def _idle() -> Pilot:
    """A pilot whose stick is nothing but the excitation (gain 1e-300, no remnant)."""
    return Pilot(gain=1e-300, remnant=0.0)


@pytest.mark.parametrize("which", ["f16", "fmu"])
def test_an_idle_pilot_flies_the_open_loop_record_bit_for_bit(which, request):
    plant = request.getfixturevalue(which)
    u = make_input("3211", T, amplitude=0.01 if which == "f16" else 0.1, pulse_s=0.45,
                   start_s=1.0)
    open_loop = plant.simulate(T, u)
    flown = plant.fly(T, u, _idle())
    assert np.array_equal(flown.outputs, open_loop.outputs)
    assert np.allclose(flown.inputs, u, rtol=0.0, atol=1e-290)  # the idle pilot adds ~1e-303
    assert np.array_equal(flown.channels["excitation"], u)


@pytest.mark.parametrize("which", ["f16", "fmu"])
def test_the_pilot_holds_attitude_and_reproduces_in_turbulence(which, request):
    plant = request.getfixturevalue(which)
    # the F-16's gain given (about its 2 rad/s crossover gain) so that its response need not
    # be measured here; the FMU's resolved on its reference model
    pilot = Pilot(gain=1.7) if which == "f16" else resolve_gain(Pilot(), plant.frequency_response)
    turbulence = Turbulence("moderate", 7)
    zero = np.zeros_like(T)
    a = flown_by(plant, pilot, T, zero, np.random.default_rng(3), turbulence)
    b = flown_by(plant, pilot, T, zero, np.random.default_rng(3), turbulence)
    assert np.array_equal(a.outputs, b.outputs) and np.array_equal(a.inputs, b.inputs)
    held = plant.fly(T, zero, dataclasses.replace(pilot, remnant=0.0), turbulence=turbulence)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    if which == "f16":  # a g-command FCS holds no attitude: the pilot's loop does better
        idle = plant.fly(T, zero, _idle(), turbulence=turbulence)
        assert rms(held.channels["theta"]) < rms(idle.channels["theta"])
    # the stick is the discrete pilot on the perceived attitude, sample by sample: replayed
    # offline on the recorded attitude it gives the recorded stick (the warm-up's state aside,
    # so compare from rest: a calm record)
    calm = plant.fly(T, zero + 0.01 * (T > 1), pilot)
    replay = DiscretePilot(pilot, T[1] - T[0], 0.01 * (T > 1))
    offline = np.array([replay.step(th) for th in calm.channels["theta"]])
    assert np.allclose(offline, calm.inputs, rtol=1e-12, atol=1e-15)
    remnant = a.channels["remnant"]
    assert np.std(remnant) > 0 and a.info["pilot_gain"] == pytest.approx(pilot.gain)
    # the remnant is pilot.remnant of the RMS of the same run's stick without remnant
    scale = pilot.remnant * rms(held.channels["pilot_stick"])
    assert 0.3 * scale < rms(remnant) < 3 * scale


def _case_text(extra: str) -> str:
    return (ROOT / "scenarios" / "f16_3211.toml").read_text() + extra


@pytest.mark.slow
def test_stepped_pilot_runs_are_identical_serial_on_two_workers_and_on_dask(tmp_path,
                                                                           cache_dir):
    text = _case_text('\n[pilot]\nkind = "attitude"\n\n[turbulence]\nseverity = "moderate"\n')
    text = text.replace("duration_s = 30.0", "duration_s = 8.0").replace(
        'method = "czt-eem-oem"', 'method = "czt-eem-oem"\nreference = "excitation"')
    text = text.split("[matrix]")[0]
    path = tmp_path / "f16_pilot.toml"
    path.write_text(text.replace('"../models/f16.toml"', f'"{ROOT / "models" / "f16.toml"}"'))
    sc = scenario.load(path)
    preps = {c.index: prepare(c, sc.base_dir) for c in sc.cases}

    def runs(name, **how):
        store = harness.open_store(sc, tmp_path / name, resume=False, fresh=True)
        with store:
            harness.run_study(sc, 2, store, preps=preps, **how)
            return {r["run_index"]: (r["estimate"], r["std_error"]) for r in store.runs(0)}

    serial = runs("serial")
    assert serial[0] != serial[1]  # each run its own gusts and remnant
    assert runs("workers", workers=2) == serial
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert runs("dask", dask_address=cluster.scheduler_address) == serial


@pytest.mark.parametrize("edit, rule", [
    ('output_property = "aero/alpha-rad"', "plant.output_property: a pilot in the loop needs "
                                            "the pitch rate"),
])
def test_a_pilot_on_a_plant_it_cannot_fly_is_one_line(edit, rule, tmp_path, capsys):
    text = _case_text('\n[pilot]\nkind = "attitude"\n').replace(
        'model = "../models/f16.toml"', f'model = "{ROOT / "models" / "f16.toml"}"\n{edit}')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        scenario.load(path)
    (line,) = str(info.value).splitlines()
    assert line.startswith(f"{path}: ") and rule in line
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and rule in err[0] and "Traceback" not in err[0]


def test_a_pilot_on_a_model_exchange_fmu_is_one_line(tmp_path):
    path = build_fmu()
    text = (ROOT / "scenarios" / "fmu_pitch_3211.toml").read_text()
    text = text.replace('path = "../build/fmu/pitch_fbw.fmu"', f'path = "{path}"').replace(
        'fmi_type = "CoSimulation"', 'fmi_type = "ModelExchange"').replace(
        'reference = "../models/fmu/pitch_fbw/reference.toml"',
        f'reference = "{ROOT / "models" / "fmu" / "pitch_fbw" / "reference.toml"}"')
    bad = tmp_path / "me.toml"
    bad.write_text(text + '\n[pilot]\nkind = "attitude"\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(bad)
    (line,) = str(info.value).splitlines()
    assert "plant.fmi_type: a pilot in the loop is stepped by the bench" in line


def test_the_pilot_study_flies_every_kind():
    sc = scenario.load(ROOT / "scenarios" / "studies" / "pilot.toml")
    kinds = {c.plant["kind"] for c in sc.cases}
    assert kinds == {"tf", "jsbsim", "fmu"}
    stepped = [c for c in sc.cases if c.plant["kind"] != "tf"]
    assert {c.turbulence["severity"] for c in stepped} == {"none", "moderate"}
    assert {c.identify["reference"] for c in stepped} == {"input", "excitation"}
    assert len({c.pilot["crossover_rad_s"] for c in stepped}) > 1
    assert dataclasses.is_dataclass(sc.cases[0])
