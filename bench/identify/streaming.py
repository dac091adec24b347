"""The LOES identified while the record grows: czt-eem-oem on running transforms.

Each sample updates the recursive transforms (:mod:`bench.identify.recursive`, Morelli 2000);
each :meth:`StreamingIdentifier.update` re-fits the LOES from them by czt-eem-oem's output-error
step (:func:`bench.identify.czt_eem_oem.fit_transforms`), warm-started from the previous update's
estimate (Morelli's real-time frequency-domain estimation re-solves from the running transforms
in the same way, there by equation error). The first update, and any whose warm start does not
converge to a stable LOES with its poles in the band, starts from the equation-error step as the
batch method does (and the final update tries both, keeping the lower cost). Its
standard errors are the batch method's covariance (white and coloured,
:mod:`bench.identify.covariance`) of the samples so far, with the noise kernel of that many
samples taken directly rather than factored. A prefix of a manoeuvre does not end at rest, so
``end_terms = "auto"`` (the command line's default) models the final transient where the
samples so far call for it, exactly as the batch method on the same prefix would.

Streaming is czt-eem-oem's, for the form ``q``: :func:`streaming_refusal` says so in one line
for any other identifier or form.
"""

from __future__ import annotations

import numpy as np

from bench import forms, loes
from bench.errors import IdentificationError
from bench.identify import czt_eem_oem
from bench.identify.base import Estimate, Settings, uniform_grid
from bench.identify.recursive import RecursiveTransform
from bench.record import Record

__all__ = ["StreamingIdentifier", "NoiseKernel", "streaming_refusal", "STREAMING_METHOD"]

STREAMING_METHOD = czt_eem_oem.NAME


def streaming_refusal(method: str, form: str = forms.DEFAULT_FORM) -> str | None:
    """Why ``method`` cannot identify while the record grows (for ``form``), or None."""
    if method != STREAMING_METHOD:
        return (f"method {method!r} identifies finished records only; streaming is "
                f"{STREAMING_METHOD}'s (running transforms, warm-started output error)")
    if form != forms.DEFAULT_FORM:
        return (f"streaming fits the form {forms.DEFAULT_FORM!r} only, not {form!r} (the "
                "running transforms hold every output; the batch identify fits the others)")
    return None


class StreamingIdentifier:
    """czt-eem-oem of the samples so far, re-fitted on demand.

    Parameters
    ----------
    settings : Settings
        czt-eem-oem's settings (grid, delay bound, end terms, covariance).
    dt : float
        Sample interval, s.
    hold : str
        How the input samples were applied (:class:`bench.record.Record`).

    Examples
    --------
    >>> from bench import loes
    >>> dt, t = 0.02, np.arange(0, 20, 0.02)
    >>> u = np.where((t > 1) & (t < 2), 1.0, 0.0)
    >>> ident = StreamingIdentifier(Settings(band_rad_s=(0.5, 8.0), points=60), dt, "zoh")
    >>> for k in range(len(t)):
    ...     ident.push(u[k], 0.1 * np.sin(t[k]) * (t[k] > 1))
    >>> ident.count
    1000
    """

    def __init__(self, settings: Settings, dt: float, hold: str):
        refusal = streaming_refusal(STREAMING_METHOD, settings.form)
        if refusal:
            raise IdentificationError(f"identify.form: {refusal}")
        self.settings, self.dt, self.hold = settings, float(dt), hold
        self.omega_rad_s = uniform_grid(settings.band_rad_s, settings.points)
        self.transform = RecursiveTransform(self.omega_rad_s, dt, hold)
        self._kernel = NoiseKernel(self.omega_rad_s, dt)
        self._u = np.empty(1024)
        self._y = np.empty(1024)
        self.theta = None        # the last estimate's parameters (with its end terms)
        self.estimate: Estimate | None = None
        self.problem: str | None = None

    @property
    def count(self) -> int:
        """Samples so far."""
        return self.transform.count

    def push(self, u: float, y: float) -> None:
        """The next sample of input and output."""
        n = self.count
        if n == len(self._u):
            self._u = np.concatenate([self._u, np.empty(n)])
            self._y = np.concatenate([self._y, np.empty(n)])
        self._u[n], self._y[n] = u, y
        self.transform.push(u, (y,))

    def record(self) -> Record:
        """The samples so far as a record (views, not copies)."""
        n = self.count
        return Record(self.dt * np.arange(n), self._u[:n], self._y[:n], self.hold)

    def update(self, final: bool = False) -> Estimate | None:
        """The LOES of the samples so far (module docstring), warm-started after the first; None
        where the samples so far hold no fit (an input not yet moved), with the reason in
        :attr:`problem`. ``final`` (the record's end) fits from the equation-error start as
        well and keeps the lower cost, so that the last estimate is the batch method's."""
        try:
            est = self._fit(final)
        except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
            self.problem = f"no fit of the first {self.count} samples ({exc})"
            return None
        self.problem = None
        return est

    def _fit(self, final) -> Estimate:
        record = self.record()
        u, y = self.transform.transforms()
        w = self.omega_rad_s
        kernel = self._kernel.at(self.count)
        est = None
        if self.theta is not None:
            est = czt_eem_oem.fit_transforms(record, self.settings, w, u, y, self.theta, kernel)
        astray = est is None or not est.converged or not loes.poles_in_band(
            est.theta, self.settings.band_rad_s)
        if astray or final:   # first update, a warm start gone astray, or the record's end
            cold = czt_eem_oem.fit_transforms(record, self.settings, w, u, y, None, kernel)
            est = cold if est is None or cold.cost <= est.cost else est
        est.extra["warm_start"] = est.extra.get("eem") is None
        self.theta = np.concatenate([est.theta, est.extra.get("end_term_values", [])])
        self.estimate = est
        return est


class NoiseKernel:
    """:func:`bench.identify.czt_eem_oem.noise_kernel` for any number of samples on one grid.

    Its Dirichlet kernels ``D(x) = sum_{k<n} exp(j x k dt)`` are the geometric series
    ``(z^n - 1) / (z - 1)``, ``z = exp(j x dt)``; at ``x = w_i -+ w_j`` the power ``z^n`` is the
    product of ``p_i = exp(j n w_i dt)`` and ``p_j`` or its conjugate, so a new ``n`` costs one
    outer product of the grid's phasors instead of three matrices of sines.
    """

    def __init__(self, omega_rad_s, dt: float):
        w = np.asarray(omega_rad_s, dtype=float)
        self.omega_rad_s, self.dt, m = w, float(dt), len(w)
        zm = np.exp(1j * (w[:, None] - w[None, :]) * dt) - 1.0
        zp = np.exp(1j * (w[:, None] + w[None, :]) * dt) - 1.0
        self._near_m = np.nonzero(np.abs(zm) < 1e-12)   # x = 0: the sum is n
        self._near_p = np.nonzero(np.abs(zp) < 1e-12)
        zm[self._near_m] = 1.0
        zp[self._near_p] = 1.0
        self._inv_m, self._inv_p = 1.0 / zm, 1.0 / zp
        self._k = np.empty((2 * m, 2 * m))

    def at(self, n_samples: int) -> np.ndarray:
        """``K`` of ``n_samples`` (``2m x 2m``, rows ``[Re; Im]``; the same array, overwritten,
        at the next call)."""
        m, k = len(self.omega_rad_s), self._k
        p = np.exp(1j * self.omega_rad_s * (n_samples * self.dt))
        dm = np.outer(p, p.conj())
        dm -= 1.0
        dm *= self._inv_m
        dm[self._near_m] = n_samples
        dp = np.outer(p, p)
        dp -= 1.0
        dp *= self._inv_p
        dp[self._near_p] = n_samples
        np.add(dm.real, dp.real, out=k[:m, :m])
        np.subtract(dm.real, dp.real, out=k[m:, m:])
        np.subtract(dm.imag, dp.imag, out=k[:m, m:])   # D(w_j - w_i) = conj(D(w_i - w_j))
        k[:2 * m] *= 0.5
        k[m:, :m] = k[:m, m:].T
        return k
