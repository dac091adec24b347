"""Twin Otter flight 017: which a1 standard error is right on SIDPAC's 0.01 Hz grid (issue 22,
docs/errbars.md): ``python -m bench.tools.twin_otter_mc DATA.csv [RUNS]``.

A plant like it (SIDPAC's loest LOES of the record, from the data README), driven by the flight's
own elevator (first sample removed as trim), white output noise of the std czt-eem-oem estimates
on the flight; czt-eem-oem on SIDPAC's grid (1.885-8.168 rad/s, 101 points, white bound) against
the Monte Carlo scatter, and beside it the independent-points figure ``s^2 (J^T J)^-1``,
``s^2 = |r|^2 / (2m - p)``: what a fit that takes every grid point as an independent observation
reports. Seed 17.
"""

from __future__ import annotations

import sys

import numpy as np

from bench import loes
from bench.identify import czt_eem_oem
from bench.identify.base import Settings, record_transforms, uniform_grid
from bench.plants import tf
from bench.record import Record

__all__ = ["SIDPAC_LOEST", "main"]

SIDPAC_LOEST = (-12.603, -20.431, 4.9827, 15.239, 0.0053)
"""b1, b0, a1, a0, tau_s of SIDPAC's loest on the record (the data README)."""
_BAND = (1.885, 8.168)
_NAMES = ("b1", "b0", "a1", "a0", "tau_s")


def _independent_points_std(rec, theta, omega):
    u, y = record_transforms(rec, omega)
    g, dg = loes.sensitivities(theta, omega)
    r, jac = y - g * u, dg * u[:, None]
    jr = np.concatenate([jac.real, jac.imag])
    rr = np.concatenate([r.real, r.imag])
    s2 = rr @ rr / (len(rr) - len(theta))
    return np.sqrt(np.diag(s2 * np.linalg.inv(jr.T @ jr)))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    data = np.genfromtxt(argv[0], delimiter=",", names=True)
    runs = int(argv[1]) if len(argv) > 1 else 300
    t = data["time_s"] - data["time_s"][0]
    u = data["elevator_deg"] - data["elevator_deg"][0]
    q = data["q_deg_s"] - data["q_deg_s"][0]
    settings = Settings(band_rad_s=_BAND, points=101, options={"covariance": "white"})
    flight = czt_eem_oem.identify(Record(t, u, q, "none"), settings)
    sigma = float(flight.extra["noise_std_estimate"])
    print(f"flight: a1 {flight.params['a1']:.4f} +- {flight.std_error['a1']:.4f}, "
          f"noise std {sigma:.4g}")
    theta = np.array(SIDPAC_LOEST)
    plant = tf.build({"kind": "tf", "num": list(theta[:2]), "den": [1.0, *theta[2:4]],
                      "delay_s": float(theta[4])})
    clean = plant.simulate(t, u).outputs
    rng = np.random.default_rng(17)
    omega = uniform_grid(_BAND, 101)
    est, se_bench, se_indep = [], [], []
    for _ in range(runs):
        rec = Record(t, u, clean + sigma * rng.standard_normal(len(t)), "zoh")
        fit = czt_eem_oem.identify(rec, settings)
        if fit.converged:
            est.append(fit.theta)
            se_bench.append(fit.std_theta)
            se_indep.append(_independent_points_std(rec, fit.theta, omega))
    scatter = np.std(est, axis=0, ddof=1)
    bench, indep = np.median(se_bench, axis=0), np.median(se_indep, axis=0)
    print(f"{len(est)} of {runs} converged")
    for i, name in enumerate(_NAMES):
        print(f"{name}: Monte Carlo std {scatter[i]:.4g}, czt-eem-oem se {bench[i]:.4g} "
              f"(ratio {scatter[i] / bench[i]:.2f}), independent points {indep[i]:.4g} "
              f"(ratio {scatter[i] / indep[i]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
