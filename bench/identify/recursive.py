"""Recursive finite Fourier transform: the identifier's transforms updated with each sample.

Morelli's recursive Fourier transform (E. A. Morelli, "Real-time parameter estimation in the
frequency domain", J. Guidance, Control, and Dynamics 23(5), 2000, eq. 9; SIDPAC ``rft``): at
sample ``n`` the running sum ``S_n(w) = S_{n-1}(w) + x_n exp(-j w n dt)`` is the sum that
:func:`bench.identify.base.czt_transform` computes over the first ``n + 1`` samples, so the
transform of the record so far is available after every sample at ``m`` complex
multiply-adds per signal. The end corrections :func:`bench.identify.base.record_transforms`
applies (the trapezoid rule for outputs and an unheld input, the hold's transfer function over
the first ``N - 1`` samples for a held input) need only the first and the last sample, so
:meth:`RecursiveTransform.transforms` returns exactly the batch ``(U, Y)`` of the samples so far.
"""

from __future__ import annotations

import numpy as np

from bench.errors import DataError
from bench.identify.base import hold_factor

__all__ = ["RecursiveTransform"]


class RecursiveTransform:
    """Running transforms of one input and ``n_outputs`` outputs on the grid ``omega_rad_s``.

    Parameters
    ----------
    omega_rad_s : ndarray
        The identifier's grid (rad/s).
    dt : float
        Sample interval (s); sample ``n`` is at ``t_n = n dt`` from the first.
    hold : str
        ``"zoh"`` (a held input) or ``"none"``, as :class:`bench.record.Record`.
    n_outputs : int, optional
        Outputs per sample.

    Examples
    --------
    >>> rt = RecursiveTransform(np.linspace(0.5, 5.0, 10), 0.02, "zoh")
    >>> for k in range(100):
    ...     rt.push(np.sin(0.1 * k), [np.cos(0.1 * k)])
    >>> u, y = rt.transforms()
    >>> u.shape, y.shape, rt.count
    ((10,), (10,), 100)
    """

    def __init__(self, omega_rad_s, dt: float, hold: str, n_outputs: int = 1):
        if not (np.isfinite(dt) and dt > 0):
            raise DataError(f"dt must be positive and finite, got {dt}")
        self.omega_rad_s = np.asarray(omega_rad_s, dtype=float)
        self.dt, self.hold, self.n_outputs = float(dt), hold, int(n_outputs)
        m = len(self.omega_rad_s)
        self._su = np.zeros(m, dtype=complex)
        self._sy = np.zeros((self.n_outputs, m), dtype=complex)
        self._hold = hold_factor(self.omega_rad_s, self.dt, hold) if hold == "zoh" else None
        self.count = 0
        self._first = self._last = self._phasor = None

    def push(self, u: float, y) -> None:
        """Add the next sample: input ``u`` and the ``n_outputs`` outputs ``y``."""
        y = np.asarray(y, dtype=float).reshape(self.n_outputs)
        phasor = np.exp(-1j * self.omega_rad_s * (self.count * self.dt))
        self._su += u * phasor
        self._sy += y[:, None] * phasor[None, :]
        if self.count == 0:
            self._first = (float(u), y.copy())
        self._last = (float(u), y.copy())
        self._phasor = phasor
        self.count += 1

    def extend(self, u, y) -> None:
        """Add a block of samples (``u`` of length ``b``, ``y`` of shape ``(b, n_outputs)`` or
        ``(b,)``): the same sums as ``b`` calls of :meth:`push`, as one matrix product."""
        u = np.asarray(u, dtype=float).reshape(-1)
        y = np.asarray(y, dtype=float).reshape(len(u), self.n_outputs)
        if not len(u):
            return
        n = self.count + np.arange(len(u))
        phasors = np.exp(-1j * np.outer(n * self.dt, self.omega_rad_s))   # (b, m)
        self._su += u @ phasors
        self._sy += y.T @ phasors
        if self.count == 0:
            self._first = (float(u[0]), y[0].copy())
        self._last = (float(u[-1]), y[-1].copy())
        self._phasor = phasors[-1]
        self.count += len(u)

    def transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, Y)`` of the samples so far, as :func:`bench.identify.base.record_transforms`
        (``Y`` of shape ``(n_outputs, m)``, or ``(m,)`` for one output)."""
        if self.count < 2:
            raise DataError(f"a transform needs at least 2 samples, got {self.count}")
        dt = self.dt
        (u0, y0), (u1, y1) = self._first, self._last
        late = self._phasor          # exp(-j w (N - 1) dt)
        y = dt * self._sy - 0.5 * dt * (y0[:, None] + y1[:, None] * late[None, :])
        if self._hold is not None:   # the first N - 1 samples, held
            u = dt * (self._su - u1 * late) * self._hold
        else:
            u = dt * self._su - 0.5 * dt * (u0 + u1 * late)
        return u, (y[0] if self.n_outputs == 1 else y)
