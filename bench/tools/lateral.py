"""Lateral LOES measurements: truth, J and J ratio, recovery and error-bar ratios per parameter.

``loes-bench run`` scores the pitch quantities only (``bench.score.stats.STAT_KEYS``; a study of
form ``p`` is refused by ``bench.scenario``), so the lateral forms are measured here from the
parts a study is made of, in the same order: the plant (``bench.plants.build``), the input
(``bench.inputs.make_input``), the noise (``bench.noise.run_rng`` per run, white, std = level x
RMS of the clean output, each output its own draws), the record, ``czt-eem-oem`` with
``Settings(form=...)``, the form's MIL-STD-1797A truth (``bench.score.truth.form_truth``) and
the form's J against the plant's response (``bench.forms.Form.mil_std_cost``). The error-bar
ratio is ``bench.score.stats``'s: Monte Carlo std (ddof 1) / mean reported standard error, over
converged runs.

Cases (:data:`PLANTS` x :data:`EXCITATIONS`): a tf plant that is itself a ``p`` LOES
(``l_p = 2.6``, ``t_r_s = 0.5``, ``tau_p_s = 0.1``), and the JSBSim F-16 lateral axis
(``models/f16_lateral.toml``: ``p`` from the lateral stick, ``beta`` from the pedal, and the
``lateral`` pair p and beta from the stick).

    python -m bench.tools.lateral [--seeds N] [--level L] [--only NAME] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from bench import forms, plants
from bench import identify as identifiers
from bench.identify.base import Settings
from bench.inputs import make_input
from bench.noise import Sensor, measure, run_rng
from bench.record import Record
from bench.score import acceptance
from bench.score.truth import form_truth

__all__ = ["PLANTS", "EXCITATIONS", "measure_case", "main"]

ROOT = Path(__file__).resolve().parents[2]
SEED = 2016
RATE_HZ = 32.0
BAND_RAD_S = (0.1, 10.0)
POINTS = 200          # czt-eem-oem's grid
TRUTH_POINTS = 60     # log grid of the MIL-STD truth, as the studies' [truth] points
METHOD = "czt-eem-oem"
_F16 = {"kind": "jsbsim", "model": "models/f16_lateral.toml"}
_PEDAL = {"input_property": "fcs/rudder-cmd-norm", "output_property": "aero/beta-rad",
          "elevator_property": "fcs/rudder-pos-norm"}

# name -> (form, plant table, input amplitude, the plant's own LOES or None)
PLANTS = {
    "p-tf": ("p", {"kind": "tf", "num": [2.6], "den": [1.0, 2.0], "delay_s": 0.1}, 1.0,
             {"l_p": 2.6, "t_r_s": 0.5, "tau_p_s": 0.1}),
    "p-f16": ("p", _F16, 0.01, None),
    "beta-f16": ("beta", {**_F16, **_PEDAL}, 0.01, None),
    "lateral-f16": ("lateral", {**_F16, "outputs": ["p", "beta"]}, 0.01, None),
}
# name -> (input parameters, record length s); the 3-2-1-1's unit pulse 0.5 s (the F-16's roll
# mode is fast: T_R ~ 0.14 s), the sweep over the band (the amplitude scales both)
EXCITATIONS = {
    "3211": ({"kind": "3211", "pulse_s": 0.5, "start_s": 1.0}, 20.0),
    "sweep": ({"kind": "sweep", "freq_start_rad_s": 0.2, "freq_end_rad_s": 12.0,
               "sweep_s": 40.0, "law": "log", "start_s": 1.0}, 50.0),
}


def _clean(plant, excitation: str, amplitude: float):
    params, duration_s = EXCITATIONS[excitation]
    time_s = np.arange(round(duration_s * RATE_HZ) + 1) / RATE_HZ
    u = make_input(params["kind"], time_s, amplitude=amplitude,
                   **{k: v for k, v in params.items() if k != "kind"})
    return plant.simulate(time_s, u)


def _measured(rng, sim, level: float) -> Record:
    """White noise on every output (std = level x its clean RMS), the outputs' draws first, in
    order, then the (noise-free) stick: the study harness's draw order."""
    dt = float(sim.time_s[1] - sim.time_s[0])
    sensor = Sensor(level=level)
    outputs = np.asarray(sim.outputs, dtype=float)
    y = (np.column_stack([measure(rng, col, dt, sensor, hold="none") for col in outputs.T])
         if outputs.ndim > 1 else measure(rng, outputs, dt, sensor, hold="none"))
    u = measure(rng, sim.inputs, dt, Sensor(), hold=sim.hold)
    return Record(sim.time_s, u, y, sim.hold)


def measure_case(name: str, excitation: str, *, seeds: int = 200, level: float = 0.10) -> dict:
    """Truth, the noise-free fit and ``seeds`` noisy fits of one case (module docstring)."""
    form_name, table, amplitude, own = PLANTS[name]
    form = forms.get(form_name)
    plant = plants.build(table, ROOT, RATE_HZ)
    truth = form_truth(form_name, plant.frequency_response, BAND_RAD_S, TRUTH_POINTS)
    omega = np.logspace(math.log10(BAND_RAD_S[0]), math.log10(BAND_RAD_S[1]), TRUTH_POINTS)
    response = np.atleast_2d(plant.frequency_response(omega))
    settings = Settings(band_rad_s=BAND_RAD_S, points=POINTS, form=form_name)
    identify = identifiers.get(METHOD)
    sim = _clean(plant, excitation, amplitude)
    clean = identify(Record(sim.time_s, sim.inputs, sim.outputs, sim.hold), settings)
    clean_j = form.mil_std_cost(clean.theta, omega, response)
    out = {
        "case": name, "excitation": excitation, "form": form_name, "method": METHOD,
        "conditions": {"band_rad_s": list(BAND_RAD_S), "points": POINTS, "rate_hz": RATE_HZ,
                       "record_s": EXCITATIONS[excitation][1], "amplitude": amplitude,
                       "input": EXCITATIONS[excitation][0], "truth_points": TRUTH_POINTS,
                       "truth_grid": "log", "noise": f"white, std = {level:g} x RMS of each "
                       "clean output", "seed": SEED, "seeds": seeds},
        "truth": {**truth.params, "cost_J": truth.cost},
        "noise_free": {"estimate": form.as_dict(clean.theta), "converged": clean.converged,
                       "J": clean_j, "J_ratio": clean_j / truth.cost if truth.cost > 0 else None,
                       "J_target": 2.0 * truth.cost + 1.0},
    }
    if own is not None:
        out["noise_free"]["relative_error_vs_plant"] = {
            k: (form.as_dict(clean.theta)[k] - v) / v for k, v in own.items()}
    out["noisy"] = _monte_carlo(identify, settings, sim, form, f"lateral/{name}/{excitation}",
                                seeds, level)
    return out


def _monte_carlo(identify, settings, sim, form, record_key: str, seeds: int, level: float):
    runs = []
    for k in range(seeds):
        est = identify(_measured(run_rng(SEED, record_key, k), sim, level), settings)
        runs.append(est)
    record_s = float(sim.time_s[-1] - sim.time_s[0])
    ok = [e for e in runs if acceptance.judge(e, tau_max_s=settings.tau_max_s,
                                              record_s=record_s).accepted]
    stats = {}
    for i, key in enumerate(form.params):
        x = np.array([e.theta[i] for e in ok])
        se = np.array([e.std_theta[i] for e in ok])
        se = se[np.isfinite(se)]
        std = float(np.std(x, ddof=1)) if len(x) > 1 else None
        mean_se = float(np.mean(se)) if len(se) else None
        stats[key] = {"mean": float(np.mean(x)) if len(x) else None, "std": std,
                      "std_error_mean": mean_se,
                      "error_bar_ratio": std / mean_se if std and mean_se else None}
    return {"runs": seeds, "converged": len(ok), "stats": stats}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.tools.lateral",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--level", type=float, default=0.10, help="noise level, fraction of RMS")
    parser.add_argument("--only", choices=tuple(PLANTS), action="append")
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    results = [measure_case(name, exc, seeds=args.seeds, level=args.level)
               for name in (args.only or PLANTS) for exc in EXCITATIONS]
    for r in results:
        nf, noisy = r["noise_free"], r["noisy"]
        ratios = ", ".join(f"{k} {v['error_bar_ratio']:.2f}" if v["error_bar_ratio"] else
                           f"{k} -" for k, v in noisy["stats"].items())
        ratio = "-" if nf["J_ratio"] is None else f"{nf['J_ratio']:.3g}"
        print(f"{r['case']:12s} {r['excitation']:6s} truth J {r['truth']['cost_J']:.3g}, "
              f"noise-free J {nf['J']:.3g} (ratio {ratio}, target <= {nf['J_target']:.3g}); "
              f"{noisy['converged']}/{noisy['runs']} converged; error-bar ratio {ratios}",
              file=sys.stderr)
    doc = {"schema_version": 1, "results": results}
    if args.json == "-":
        json.dump(doc, sys.stdout, indent=1, default=float)
    elif args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
