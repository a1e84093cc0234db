"""The numpy fast path (terramech._fast) equals the shared body (equations.contact_forces) to 1e-12.

The fast path evaluates the same equations in another order (see its module docstring), so the
two may differ by rounding only. Errors are relative to the force scale max(|W|, |DP|) (DP alone
crosses zero, W alone nears zero for theta2 well beyond a shallow theta1) and, for T, to
max(|T|, R max(|W|, |DP|)). theta1 starts at 0.05 rad: below that the shared body's own rounding
grows (j = R[(theta1 - theta) - (1 - s)(sin theta1 - sin theta)] cancels like eps / theta1^2 at
low slip) and exceeds 1e-12 of the tiny forces there, while the fast path stays closer to an
extended-precision evaluation.
"""
import threading

import numpy as np
import pytest

import terramech as tm
from terramech import _fast
from terramech._batch import FlatSoil, evaluate, evaluate_reference

SOILS = [tm.load_soil(name) for name in tm.list_soils()]
# smooth rims: the shared body here is _batch.evaluate_reference; grousered wheels: test_terramech_grousers.py
WHEELS = [w for w in map(tm.load_wheel, tm.list_wheels()) if not w.grousered]
TOLERANCE = 1e-12


def _worst(fast, ref, radius_m):
    fast, ref = np.asarray(fast), np.asarray(ref)
    force = np.maximum(np.abs(ref[0]), np.abs(ref[1]))
    torque = np.maximum(np.abs(ref[2]), radius_m * force)
    return float(max(np.max(np.abs(fast[0] - ref[0]) / force), np.max(np.abs(fast[1] - ref[1]) / force),
                     np.max(np.abs(fast[2] - ref[2]) / torque)))


def _cases(rng, size):
    theta1 = rng.uniform(0.05, np.pi / 2, size)
    slip = rng.uniform(0.0, 0.999999, size)
    theta2 = rng.uniform(0.0, np.pi / 2, size)  # includes theta2 > theta1 (camera-measured)
    edges = [(0.05, 0.0, 0.0), (0.05, 0.999999, np.pi / 2), (np.pi / 2, 0.0, 0.0), (np.pi / 2, 0.95, np.pi / 2),
             (np.pi / 2, 0.999999, 0.0), (0.3, 0.5, 1e-9)]
    for i, (t1, s, t2) in enumerate(edges):
        theta1[i], slip[i], theta2[i] = t1, s, t2
    return theta1, slip, theta2


@pytest.mark.parametrize("nodes", [8, 16, 32])
def test_fast_path_equals_shared_body_over_the_library(nodes):
    rng = np.random.default_rng(nodes)
    for soil in SOILS:
        for wheel in WHEELS:
            theta1, slip, theta2 = _cases(rng, 1500)
            flat = FlatSoil.from_soil(soil, theta1.shape)
            args = (theta1, slip, theta2, flat, wheel.radius_m, wheel.width_m, nodes)
            err = _worst(evaluate(*args), evaluate_reference(*args), wheel.radius_m)
            assert err <= TOLERANCE, (soil.name, wheel.name, err)


def test_fast_path_blocks_and_scalar_theta2():
    """Several blocks, a partial sub-block and a partial block; theta2 given as one number."""
    rng = np.random.default_rng(1)
    size = 2 * _fast.BLOCK + _fast.SUB + 7
    theta1, slip, _ = _cases(rng, size)
    soil, wheel = tm.load_soil("mars_simulant_zhou2023"), WHEELS[0]  # slip-sinkage: n varies
    flat = FlatSoil.from_soil(soil, theta1.shape)
    for theta2 in (0.0, 0.2):
        args = (theta1, slip, theta2, flat, wheel.radius_m, wheel.width_m, 16)
        assert _worst(evaluate(*args), evaluate_reference(*args), wheel.radius_m) <= TOLERANCE
    for size in (1, 2, _fast.SUB - 1, _fast.SUB + 1):
        args = (theta1[:size], slip[:size], 0.1, FlatSoil.from_soil(soil, (size,)), wheel.radius_m,
                wheel.width_m, 16)
        assert _worst(evaluate(*args), evaluate_reference(*args), wheel.radius_m) <= TOLERANCE


@pytest.mark.parametrize("form", ["bekker", "reece"])
def test_fast_path_with_array_soils_and_wheels(form):
    """Every soil parameter and the wheel dimensions varying per element."""
    rng = np.random.default_rng(3)
    size = 3000
    theta1, slip, theta2 = _cases(rng, size)
    moduli = ({"kc": rng.uniform(0.0, 1e5, size), "kphi": rng.uniform(1e4, 6e6, size)} if form == "bekker"
              else {"k1": rng.uniform(0.0, 2e4, size), "k2": rng.uniform(1e4, 2e6, size)})
    build = tm.Soil.bekker if form == "bekker" else tm.Soil.reece
    soil = build(**moduli, n=rng.uniform(0.1, 1.6, size), n1=rng.uniform(-0.05, 0.5, size),
                 c=rng.uniform(0.0, 7e4, size), phi_deg=rng.uniform(5.0, 45.0, size), K=rng.uniform(0.005, 0.05, size),
                 c1=rng.uniform(0.0, 0.6, size), c2=rng.uniform(0.0, 0.4, size))
    radius, width = rng.uniform(0.05, 0.5, size), rng.uniform(0.03, 0.4, size)
    args = (theta1, slip, theta2, FlatSoil.from_soil(soil, (size,)), radius, width, 16)
    assert _worst(evaluate(*args), evaluate_reference(*args), radius) <= TOLERANCE


def test_series_for_sine_and_versine():
    t = np.linspace(0.0, np.pi / 2, 20001)[1:]
    c, d = _fast.series_coefficients()
    assert (c[0], d[0]) == (1.0, 0.5)
    poly = np.polynomial.polynomial.polyval
    sin_t = t * poly(t * t, c)
    vers_t = t * t * poly(t * t, d)
    assert np.max(np.abs(sin_t / np.sin(t) - 1.0)) < 3e-15
    assert np.max(np.abs(vers_t / (2.0 * np.sin(0.5 * t) ** 2) - 1.0)) < 3e-15


def test_fast_path_is_thread_safe():
    """Work buffers are per thread: concurrent calls give the serial results bit for bit."""
    rng = np.random.default_rng(4)
    theta1, slip, theta2 = _cases(rng, _fast.BLOCK + 100)
    soil, wheel = SOILS[0], WHEELS[0]
    flat = FlatSoil.from_soil(soil, theta1.shape)
    args = (theta1, slip, theta2, flat, wheel.radius_m, wheel.width_m, 16)
    expected = np.array(evaluate(*args))
    results = [None] * 4

    def run(i):
        for _ in range(3):
            results[i] = np.array(evaluate(*args))

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for result in results:
        np.testing.assert_array_equal(result, expected)


def test_compiled_model_functions_give_the_symbolic_numbers(tmp_path, monkeypatch):
    """The estimator's model functions compiled to C (terramech.estimate._compiled, the offline
    default where a C compiler is found) against the casadi SX functions they come from, on random
    in-domain inputs of a 100-slot window."""
    import shutil

    from terramech.estimate import _DIM, _PAD, SoilPrior, _compiled, _sample_functions

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("TERRAMECH_CACHE_DIR", str(tmp_path))
    wheel = tm.load_wheel("probe_wheel")
    symbolic = _sample_functions(float(wheel.radius_m), float(wheel.width_m), 8, False)
    rng = np.random.default_rng(4)
    size = 100
    data = np.repeat(_PAD[:, None], size, axis=1)
    data[0] = rng.uniform(0.2, 0.6, size)  # theta1_ref
    data[2] = rng.uniform(0.05, 0.5, size)  # slip
    data[3] = rng.uniform(0.0, 0.2, size)  # theta2
    data[9:12] = rng.uniform(1.0, 60.0, (3, size))
    data[[12, 16, 20]] = 1.0  # A = I
    data[22] = 1.0  # weight
    x, lat = rng.normal(0.0, 0.5, _DIM), rng.normal(0.0, 1.0, (2, size))
    prior = SoilPrior.generic("sand")
    # the residuals and Jacobians (the largest of them; gn and predict are compiled the same way)
    f = symbolic["linear"].map(size, "serial")
    g = _compiled(symbolic["linear"]).map(size, "serial")
    for a, b in zip(f(x, prior.mean, prior.std, lat, data), g(x, prior.mean, prior.std, lat, data)):
        np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-12, atol=1e-12)
    assert len(list(tmp_path.glob("*.so"))) == 1  # cached where TERRAMECH_CACHE_DIR says


def test_compile_failure_is_one_clear_error(tmp_path, monkeypatch):
    from terramech.errors import TerramechError
    from terramech.estimate import _compiled, _sample_functions

    monkeypatch.setenv("TERRAMECH_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    wheel = tm.load_wheel("probe_wheel")
    f = _sample_functions(float(wheel.radius_m), float(wheel.width_m), 8, False)["predict"]
    with pytest.raises(TerramechError, match="could not compile 'predict'.*use jit=False"):
        _compiled(f)


@pytest.mark.parametrize("setting, threads", [("1", 1), ("3", 3), ("0", 1), ("two", 1), (None, None)])
def test_thread_count_setting(monkeypatch, setting, threads):
    if setting is None:
        monkeypatch.delenv("TERRAMECH_THREADS", raising=False)
        assert 1 <= _fast.thread_count() <= _fast.MAX_THREADS
    else:
        monkeypatch.setenv("TERRAMECH_THREADS", setting)
        assert _fast.thread_count() == threads


def test_blocks_on_threads_give_the_one_thread_numbers_bit_for_bit(monkeypatch):
    """A problem of at least THREAD_MIN elements runs its blocks side by side: the same numbers,
    and a skid and slip-sinkage mix (the blocks' two kinds) with a partial last block."""
    rng = np.random.default_rng(5)
    size = _fast.THREAD_MIN + 3 * _fast.BLOCK + 11
    theta1, slip, theta2 = _cases(rng, size)
    slip[: size // 3] *= -1.0  # skid elements in the first blocks only
    soil, wheel = tm.load_soil("mars_simulant_zhou2023"), WHEELS[0]
    args = (theta1, slip, theta2, FlatSoil.from_soil(soil, theta1.shape), wheel.radius_m, wheel.width_m, 16)
    monkeypatch.setenv("TERRAMECH_THREADS", "1")
    serial = np.array(evaluate(*args))
    monkeypatch.setenv("TERRAMECH_THREADS", "3")
    np.testing.assert_array_equal(np.array(evaluate(*args)), serial)
    check = slice(size - 2000, size)  # and the shared body where the last block ends
    ref = evaluate_reference(theta1[check], slip[check], theta2[check], FlatSoil.from_soil(soil, (2000,)),
                             wheel.radius_m, wheel.width_m, 16)
    assert _worst(serial[:, check], ref, wheel.radius_m) <= TOLERANCE


def test_a_forked_child_runs_its_own_threads(monkeypatch):
    """A process-pool worker forked after the parent used the thread pool gets the numbers too
    (an inherited pool has no threads: without its own, the child would wait for ever)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    monkeypatch.setenv("TERRAMECH_THREADS", "2")
    rng = np.random.default_rng(6)
    theta1, slip, theta2 = _cases(rng, _fast.THREAD_MIN)
    soil, wheel = SOILS[0], WHEELS[0]
    args = (theta1, slip, theta2, FlatSoil.from_soil(soil, theta1.shape), wheel.radius_m, wheel.width_m, 16)
    expected = np.array(evaluate(*args))  # the parent's pool now exists
    with multiprocessing.get_context("fork").Pool(1) as pool:
        result = pool.apply_async(_evaluate_sum, (args,)).get(timeout=60)
    assert result == float(expected.sum())


def _evaluate_sum(args):
    return float(np.array(evaluate(*args)).sum())
