"""Recursive transforms and the streaming identifier against the batch czt-eem-oem."""

import numpy as np
import pytest
import scipy.signal

from bench import loes
from bench.errors import DataError, IdentificationError
from bench.identify import czt_eem_oem
from bench.identify.base import Settings, record_transforms, uniform_grid
from bench.identify.recursive import RecursiveTransform
from bench.identify.streaming import NoiseKernel, StreamingIdentifier, streaming_refusal
from bench.record import Record


def _random_record(rng, n, k, hold):
    t = 0.02 * np.arange(n)
    y = rng.standard_normal((n, k)) if k > 1 else rng.standard_normal(n)
    return Record(t, rng.standard_normal(n), y, hold)


@pytest.mark.parametrize("hold", ["zoh", "none"])
@pytest.mark.parametrize("outputs", [1, 3])
def test_recursive_transform_equals_the_batch_transform_with_its_end_corrections(hold, outputs):
    # the bound: 1e-10 of the largest bin's magnitude (CZT and the direct sum round
    # differently; both are sums of N terms of size dt)
    rng = np.random.default_rng(7)
    omega = uniform_grid((0.2, 12.0), 150)
    for n in (2, 3, 57, 1000):
        rec = _random_record(rng, n, outputs, hold)
        rt = RecursiveTransform(omega, rec.dt, hold, outputs)
        for k in range(n):
            rt.push(rec.inputs[k], rec.output_columns()[:, k])
        u, y = rt.transforms()
        ub, yb = record_transforms(rec, omega)
        assert np.shape(y) == np.shape(yb)
        assert np.max(np.abs(u - ub)) <= 1e-10 * np.max(np.abs(ub))
        assert np.max(np.abs(y - yb)) <= 1e-10 * np.max(np.abs(yb))


def test_block_update_equals_sample_updates():
    rng = np.random.default_rng(3)
    omega = uniform_grid((0.1, 10.0), 80)
    rec = _random_record(rng, 400, 2, "zoh")
    one, block = (RecursiveTransform(omega, rec.dt, "zoh", 2) for _ in range(2))
    for k in range(400):
        one.push(rec.inputs[k], rec.outputs[k])
    block.extend(rec.inputs[:150], rec.outputs[:150])
    block.extend(rec.inputs[150:], rec.outputs[150:])
    for a, b in zip(one.transforms(), block.transforms(), strict=True):
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))


def test_recursive_transform_refuses_too_few_samples():
    rt = RecursiveTransform(uniform_grid((0.1, 10.0), 10), 0.02, "zoh")
    rt.push(1.0, [0.0])
    with pytest.raises(DataError, match="at least 2 samples, got 1"):
        rt.transforms()


@pytest.mark.parametrize("n", [2, 37, 960, 5241])
def test_noise_kernel_series_equals_the_batch_kernel(n):
    omega = uniform_grid((0.1, 10.0), 120)
    k = czt_eem_oem.noise_kernel(n, 1 / 32, omega)
    assert np.max(np.abs(NoiseKernel(omega, 1 / 32).at(n) - k)) <= 1e-12 * np.max(np.abs(k))


def _loes_record(seed=0, noise=0.1, duration_s=20.0):
    dt = 1 / 50
    t = np.arange(0.0, duration_s, dt)
    u = np.where((t > 1) & (t <= 3), 1.0, 0.0) - np.where((t > 3) & (t <= 5), 1.0, 0.0)
    theta = loes.from_modal(0.6, 3.0, 1.2, 0.08)
    lag = int(round(theta[4] / dt))  # a delay of whole samples on a held input: exact
    _, y, _ = scipy.signal.lsim(([theta[0], theta[1]], [1.0, theta[2], theta[3]]),
                                np.concatenate([np.zeros(lag), u[:len(u) - lag]]), t,
                                interp=False)
    rng = np.random.default_rng(seed)
    return Record(t, u, y + noise * np.std(y) * rng.standard_normal(len(t)), "zoh")


@pytest.mark.parametrize("end_terms", ["off", "auto"])
def test_streaming_estimate_at_the_end_reaches_the_batch_minimum(end_terms):
    rec = _loes_record()
    settings = Settings(band_rad_s=(0.3, 12.0), points=120, end_terms=end_terms)
    batch = czt_eem_oem.identify(rec, settings)
    ident = StreamingIdentifier(settings, rec.dt, rec.hold)
    updates = 0
    for k in range(len(rec.time_s)):
        ident.push(rec.inputs[k], rec.outputs[k])
        if ident.count % 25 == 0:
            ident.update()
            updates += 1
    est = ident.update(final=True)
    assert updates == len(rec.time_s) // 25 
    tol = np.maximum(1e-6 * np.abs(batch.theta), 1e-3 * batch.std_theta)  # the bound
    assert np.all(np.abs(est.theta - batch.theta) <= tol)
    # the same covariance: the kernel summed directly against its factor, to rounding
    np.testing.assert_allclose(est.std_theta, batch.std_theta, rtol=1e-6)


def test_streaming_update_before_the_input_moves_has_no_fit():
    rec = _loes_record()
    ident = StreamingIdentifier(Settings(band_rad_s=(0.3, 12.0), points=60), rec.dt, "zoh")
    for k in range(40):  # 0.8 s, the input starts at 1 s
        ident.push(rec.inputs[k], rec.outputs[k])
    assert ident.update() is None
    assert ident.problem.startswith("no fit of the first 40 samples")


def test_other_identifiers_and_forms_refuse_streaming_in_one_line():
    assert streaming_refusal("czt-eem-oem") is None
    for method in ("fft-ls", "cifer-mil", "time-oe"):
        why = streaming_refusal(method)
        assert method in why and "\n" not in why
    assert "form 'q' only" in streaming_refusal("czt-eem-oem", "q+nz")
    with pytest.raises(IdentificationError, match="form 'q' only"):
        StreamingIdentifier(Settings(form="q+nz"), 0.02, "zoh")
