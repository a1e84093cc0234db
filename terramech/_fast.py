"""numpy fast path of :func:`terramech.equations.contact_forces`: the same equations, reordered.

:func:`evaluate` returns what ``contact_forces(..., xp=numpy)`` returns (the tests hold the two to
1e-12) with the same Gauss-Legendre nodes, weights and substitution, and the same stress laws
(:mod:`terramech.equations` supplies n, k, theta_m and the nodes). What changes is the order of
evaluation, so that numpy does about half the work:

1. **Trigonometry at the nodes by angle addition.** In front of theta_m the rim angle is
   theta = theta1 - delta, delta = (theta1 - theta_m) q; behind it theta = A + eta with
   A = (theta_m - theta2) / 2 and eta = (theta_m + theta2)(q - 1/2), so |delta|, |eta| <= pi/2.
   Every trigonometric quantity is a combination of sin, cos of theta1 or A (one value per
   element) and sin, 1 - cos of delta or eta (one value per node). The latter are polynomials
   in the span with node-dependent coefficients, so for a block of elements they come from one
   small matrix product (powers of the span times a fixed table) instead of a sine per node:
   numpy's float64 sine costs about ten multiplications here. The polynomial is the
   Chebyshev-economised series of sin t / t and (1 - cos t) / t^2 on |t| <= pi/2
   (:func:`series_coefficients`, relative error about 1e-15), so ``cos theta - cos theta1``
   and ``sin theta1 - sin theta`` keep full relative precision next to theta1.
2. **-j/K at the nodes the same way.** The Janosi-Hanamoto displacement
   j = R[(theta1 - theta) - (1 - i)(sin theta1 - sin theta)] (i = s driving, s / (1 + s) skid:
   :func:`terramech.equations.wong_slip`) is linear in sin and 1 - cos of the node offset, so
   j/K is a third matrix product per region.
3. **Angle addition pulled out of the node sums.** sum w sigma cos(theta) =
   cos(theta1) sum w sigma cos(delta) + sin(theta1) sum w sigma sin(delta), and likewise for the
   rear about A: the node sums need only sigma and tau against sin and 1 - cos of the offsets,
   and the rotation is applied once per element afterwards.
4. **Weights folded into the stresses** (w gap^n and w (c + sigma tan phi)), the
   per-element factor k R^n applied after the node sums, and 1 - exp(-j/K) written as
   -expm1(-j/K) (the same number, without the cancellation near theta1). Blocks holding a skid
   element take the signed law sign(j)(1 - exp(-|j|/K)) as copysign(expm1(-|j/K|), -j/K), which
   equals expm1(-j/K) wherever j >= 0, so driving elements get the same numbers in either kind
   of block; blocks of driving elements only skip the two extra passes.
5. **Blocks that stay in cache.** Elements go through in blocks of :data:`BLOCK`, nodes x elements
   arrays in sub-blocks of :data:`SUB` columns, all in per-thread buffers allocated once.

A grousered wheel (``shear_radius_m``, Ding et al. 2011: :mod:`terramech.equations`, "Grousers")
changes two things only: a = R_s / K in j / K, and the strength w (c + sigma tan phi) times R_s / R
before it multiplies the shear law, with R_s R b for the torque's R^2 b; a smooth rim skips both.

Valid for the domain the public functions check: 0 <= theta1 <= pi/2, 0 <= theta2 <= pi/2,
-1 < s < 1, 0 <= c1 + c2 |s| <= 1 (so |delta|, |eta| <= pi/2, where the polynomial is fitted).
"""
from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev, polynomial

from .equations import max_stress_angle, pressure_modulus, quadrature_nodes, sinkage_exponent, wong_slip

__all__ = ["evaluate", "series_coefficients", "thread_count", "SERIES_TERMS", "BLOCK", "SUB", "THREAD_MIN",
           "MAX_THREADS"]

#: Terms of each economised series (degree SERIES_TERMS - 1 in t^2).
SERIES_TERMS = 8
_POWERS = 2 * SERIES_TERMS  # rows alpha^1 .. alpha^16, odd rows for sin, even rows for 1 - cos
#: Elements per block (per-element arrays of this length stay in cache).
BLOCK = 8192
#: Elements per sub-block of the nodes x elements arrays (a few of them fit the L2 cache).
SUB = 1024
#: Elements from which :func:`evaluate` runs its blocks on several threads (:func:`thread_count`):
#: below it a thread pool's hand-over costs more than it saves.
THREAD_MIN = 4 * BLOCK
#: Most threads :func:`evaluate` uses by default.
MAX_THREADS = 4
_SUMS = 11


@lru_cache(maxsize=1)
def series_coefficients() -> tuple[np.ndarray, np.ndarray]:
    """Coefficients c, d with sin t = t sum c_i t^(2i) and 1 - cos t = t^2 sum d_i t^(2i).

    Chebyshev-economised on 0 <= t^2 <= (pi/2)^2 from the Taylor series, with the leading terms
    c_0 = 1 and d_0 = 1/2 kept exact; relative error about 1e-15 for |t| <= pi/2.
    """
    top = (math.pi / 2) ** 2
    y = (np.cos(np.pi * (np.arange(64) + 0.5) / 64) + 1.0) * (0.5 * top)  # Chebyshev points in t^2
    out = []
    for first in (1, 2):  # sin t / t = sum (-1)^i y^i / (2i + 1)!, (1 - cos t) / t^2: (2i + 2)!
        # Taylor tail (series - leading term) / y, summed to far below double precision.
        term = np.full_like(y, -1.0 / math.factorial(first + 2))
        tail = np.zeros_like(y)
        for i in range(30):
            tail += term
            term = term * -y / ((2 * i + first + 3) * (2 * i + first + 4))
        fit = chebyshev.Chebyshev.fit(y, tail, SERIES_TERMS - 2, domain=[0.0, top])
        out.append(np.concatenate(([1.0 / math.factorial(first)], fit.convert(kind=polynomial.Polynomial).coef)))
    return out[0], out[1]


@lru_cache(maxsize=16)
def _tables(nodes: int):
    """Per-node tables: the series in q (front) and q - 1/2 (rear), weights, ones."""
    q, w = np.array(quadrature_nodes(nodes)).T
    c, d = series_coefficients()
    i = np.arange(SERIES_TERMS)

    def basis(x):
        sin_part = c * x[:, None] ** (2 * i + 1)
        vers_part = d * x[:, None] ** (2 * i + 2)
        both = np.empty((x.size, _POWERS + 1))  # columns alpha^1 .. alpha^16 interleaved, then 1
        both[:, 0:_POWERS:2], both[:, 1:_POWERS:2], both[:, _POWERS] = sin_part, vers_part, 1.0
        return np.ascontiguousarray(sin_part), np.ascontiguousarray(vers_part), both

    return (*basis(q), *basis(q - 0.5), w[:, None].copy(), np.ones(q.size))


_LOCAL = threading.local()


def _workspace(nodes_count: int):
    """Per-thread buffers: one allocation, each buffer at its own offset modulo 4 kB.

    Equal-sized buffers at equal page offsets slow numpy's streaming loops markedly on this
    hardware (4 kB aliasing), so successive buffers are shifted by 192 bytes.
    """
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = {}
    key = (nodes_count, SUB, BLOCK)
    if key not in cache:
        if len(cache) >= 4:  # a few node counts at most (the convergence test sweeps eight)
            cache.clear()
        shapes = [(nodes_count, SUB)] * 9 + [(_POWERS, 2, SUB), (_POWERS + 1, 2, SUB), (_SUMS, BLOCK)]
        sizes = [int(np.prod(s)) for s in shapes]
        shift = 24
        raw = np.empty(sum(sizes) + shift * len(sizes) + 512)
        at = (-raw.ctypes.data // 8) % 512
        views = []
        for shape, size in zip(shapes, sizes):
            views.append(raw[at:at + size].reshape(shape))
            at += size + shift
        cache[key] = (views[:9], views[9], views[10], views[11])
    return cache[key]


def _part(value, part):
    return value[part] if isinstance(value, np.ndarray) and value.ndim else value


def evaluate(theta1, slip, theta2, soil, radius_m, width_m, nodes: int, shear_radius_m=None) -> np.ndarray:
    """W, DP, T (rows of a (3, N) array) for 1-D ``theta1``; see :func:`terramech._batch.evaluate`.

    ``slip``, ``theta2``, ``radius_m``, ``width_m``, ``shear_radius_m`` and the fields of ``soil``
    (a :class:`terramech._batch.FlatSoil`) are scalars or flat arrays of the length of ``theta1``.
    ``shear_radius_m`` is the grousered wheel's R_s (the ``shear_radius_m`` of
    :func:`terramech.equations.contact_forces`); None, a smooth rim, adds no operation.
    """
    size = theta1.size
    out = np.empty((3, size))
    tables = _tables(nodes)

    def run(start):
        part = slice(start, min(start + BLOCK, size))
        _block(out[:, part], theta1[part], _part(slip, part), _part(theta2, part), soil.take(part),
               _part(radius_m, part), _part(width_m, part), tables, _workspace(tables[-1].size),
               _part(shear_radius_m, part))

    starts = range(0, size, BLOCK)
    threads = thread_count() if size >= THREAD_MIN else 1
    if threads > 1:
        # the blocks are independent and numpy releases the GIL inside its loops and matrix
        # products, so they run side by side; each thread writes its own columns of ``out``
        list(_pool(threads).map(run, starts))
    else:
        for start in starts:
            run(start)
    return out


def thread_count() -> int:
    """Threads :func:`evaluate` spreads a large problem over (at least :data:`THREAD_MIN` elements).

    ``TERRAMECH_THREADS`` in the environment sets it (1: one thread, for a caller that already
    runs one process per core); by default the cores this process may run on, at most
    :data:`MAX_THREADS`. A value that is not a positive integer counts as 1.
    """
    text = os.environ.get("TERRAMECH_THREADS")
    if text is None:
        return min(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1,
                   MAX_THREADS)
    try:
        return max(int(text), 1)
    except ValueError:
        return 1


@lru_cache(maxsize=4)
def _pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="terramech")


if hasattr(os, "register_at_fork"):
    # a forked child (a process-pool worker) inherits the pool without its threads: work handed
    # to it would wait for ever, so the child makes its own
    os.register_at_fork(after_in_child=_pool.cache_clear)


def _block(out, theta1, slip, theta2, soil, radius_m, width_m, tables, work, shear_radius_m=None):
    f_sin, f_vers, f_all, r_sin, r_vers, r_all, w_col, ones = tables
    nodes_count = w_col.shape[0]
    size = theta1.size
    # ---- per element (arrays of the block length, or scalars)
    if np.ndim(soil.n1) == 0 and soil.n1 == 0.0 and np.ndim(soil.n0) == 0:
        n = soil.n0  # n0 + 0 s, without an array of copies
    else:
        n = sinkage_exponent(soil, slip)
    k_rn = pressure_modulus(soil, width_m, n) * radius_m**n  # sigma = k R^n gap^n
    theta_m = max_stress_angle(soil, theta1, slip)
    kappa = np.tan(soil.phi_rad) * k_rn  # sigma tan(phi) = kappa gap^n
    # Ding et al. 2011 grousers: j on the shear radius R_s (a = R_s / K) and tau scaled by R_s / R
    # on the rim's R b dtheta (through the strength below); T = R_s R b int (R_s / R) tau.
    grousered = shear_radius_m is not None
    a = (shear_radius_m if grousered else radius_m) / soil.K
    i = wong_slip(slip, np)  # Wong's slip: 1 - i = v / (omega R); i = s bit for bit when driving
    b = a * (1.0 - i)
    skid = bool(np.any(np.asarray(slip) < 0.0))
    half = np.sin(0.5 * theta1)  # sin, cos and 1 - cos of theta1 from one sine (theta1 <= pi/2)
    vers1 = 2.0 * half * half
    sin1, cos1 = 2.0 * half * np.sqrt(1.0 - half * half), 1.0 - vers1
    mid = 0.5 * (theta_m - theta2)  # A: the rear expansion point, |A| <= pi/4
    half = np.sin(0.5 * mid)
    sin_a, cos_a = 2.0 * half * np.sqrt(1.0 - half * half), 1.0 - 2.0 * half * half
    span_f = theta1 - theta_m
    span_r = theta_m + theta2
    seeds = np.empty((2, 2, size))  # [alpha, alpha^2] x [front, rear]
    seeds[0, 0], seeds[0, 1] = span_f, span_r
    np.multiply(seeds[0], seeds[0], out=seeds[1])
    # Janosi-Hanamoto displacement, j = R[(theta1 - theta) - (1 - i)(sin theta1 - sin theta)]; with
    # a = R/K and b = (R/K)(1 - i):
    #   front, theta = theta1 - delta:  -j/K = b cos(theta1) sin(delta) + b sin(theta1) (1 - cos delta) - a delta
    #   rear, theta = A + eta:          -j/K = b (sin theta1 - sin A) - a (theta1 - A) + a eta
    #                                          - b cos(A) sin(eta) + b sin(A) (1 - cos eta)
    # As series in the span alpha: odd powers (sin) x shear[0], even powers (1 - cos) x shear[1];
    # a delta and a eta join the alpha^1 row (first), the rest is a constant (const).
    shear = np.empty((2, 2, size))  # [odd, even] x [front, rear]
    np.multiply(b, cos1, out=shear[0, 0])
    np.multiply(b, sin1, out=shear[1, 0])
    np.multiply(-b, cos_a, out=shear[0, 1])
    np.multiply(b, sin_a, out=shear[1, 1])
    first = np.empty((2, size))
    first[0] = -(a * i + b * vers1) * span_f  # (b cos theta1 - a) span_f, without cancellation
    first[1] = (a - b * cos_a) * span_r
    const = np.zeros((2, size))
    const[1] = b * (sin1 - sin_a) - a * (theta1 - mid)
    n_row = n if np.ndim(n) == 0 else np.broadcast_to(n, (size,))
    kappa_row = kappa if np.ndim(kappa) == 0 else np.broadcast_to(kappa, (size,))
    c_row = soil.c if np.ndim(soil.c) == 0 else np.broadcast_to(soil.c, (size,))
    wc_scalar = w_col * soil.c if np.ndim(soil.c) == 0 else None
    if grousered:
        ratio = shear_radius_m / radius_m
        ratio_row = ratio if np.ndim(ratio) == 0 else np.broadcast_to(ratio, (size,))

    slots, powers_buf, shear_buf, sums = work
    sums = sums[:, :size]
    width = min(powers_buf.shape[-1], size)
    if width < powers_buf.shape[-1]:
        slots = [s.ravel()[:nodes_count * width].reshape(nodes_count, width) for s in slots]
    for start in range(0, size, width):
        stop = min(start + width, size)
        cnt = stop - start
        sub = slice(start, stop)
        if cnt == width:
            pw, sp = powers_buf[..., :width], shear_buf[..., :width]
            sin_d, vers_d, mj_f, wg, mj_r, sin_e, vers_e, ws, spare = slots
        else:
            pw, sp = powers_buf[..., :cnt], shear_buf[..., :cnt]
            sin_d, vers_d, mj_f, wg, mj_r, sin_e, vers_e, ws, spare = (
                s.ravel()[:nodes_count * cnt].reshape(nodes_count, cnt) for s in slots)
        # powers alpha^1 .. alpha^16 of both spans, by doubling
        pw[0:2] = seeds[:, :, sub]
        np.multiply(pw[0:2], pw[1], out=pw[2:4])
        np.multiply(pw[0:4], pw[3], out=pw[4:8])
        np.multiply(pw[0:8], pw[7], out=pw[8:16])
        np.multiply(pw.reshape(SERIES_TERMS, 2, 2, cnt), shear[:, :, sub],
                    out=sp[:_POWERS].reshape(SERIES_TERMS, 2, 2, cnt))
        sp[0] = first[:, sub]
        sp[_POWERS] = const[:, sub]
        # nodes x elements: sin / 1 - cos of delta (front) and eta (rear), and -j/K
        np.matmul(f_sin, pw[0::2, 0], out=sin_d)
        np.matmul(f_vers, pw[1::2, 0], out=vers_d)
        np.matmul(f_all, sp[:, 0], out=mj_f)
        np.matmul(r_all, sp[:, 1], out=mj_r)
        np.matmul(r_sin, pw[0::2, 1], out=sin_e)
        np.matmul(r_vers, pw[1::2, 1], out=vers_e)
        # gap = cos theta - cos theta1 = sin theta1 sin delta - cos theta1 (1 - cos delta) >= 0;
        # the rear shares it through the Wong-Reece equivalent angle (same q).
        np.multiply(sin_d, sin1[sub], out=wg)
        np.multiply(vers_d, cos1[sub], out=ws)
        wg -= ws
        np.fmax(wg, 0.0, out=wg)
        np.power(wg, n_row if np.ndim(n_row) == 0 else n_row[sub], out=wg)
        wg *= w_col  # w gap^n; sigma = k R^n gap^n
        np.multiply(wg, kappa_row if np.ndim(kappa_row) == 0 else kappa_row[sub], out=ws)
        ws += wc_scalar if wc_scalar is not None else w_col * c_row[sub]  # w (c + sigma tan phi)
        if grousered:  # w (R_s / R)(c + sigma tan phi): the shear on the rim's area element
            ws *= ratio_row if np.ndim(ratio_row) == 0 else ratio_row[sub]
        for mj in (mj_f, mj_r):  # -w tau = w (c + sigma tan phi) expm1(-j/K)
            if skid:  # signed law: -tau / strength = copysign(expm1(-|j/K|), -j/K), bounded for j < 0
                np.copysign(mj, -1.0, out=spare)  # -|j/K| in one pass
                np.expm1(spare, out=spare)
                np.copysign(spare, mj, out=mj)
            else:
                np.expm1(mj, out=mj)
            mj *= ws
        np.einsum("km,km->m", wg, sin_d, out=sums[0, sub])
        np.einsum("km,km->m", wg, vers_d, out=sums[1, sub])
        np.einsum("km,km->m", mj_f, sin_d, out=sums[2, sub])
        np.einsum("km,km->m", mj_f, vers_d, out=sums[3, sub])
        np.einsum("km,km->m", wg, sin_e, out=sums[4, sub])
        np.einsum("km,km->m", wg, vers_e, out=sums[5, sub])
        np.einsum("km,km->m", mj_r, sin_e, out=sums[6, sub])
        np.einsum("km,km->m", mj_r, vers_e, out=sums[7, sub])
        np.matmul(ones, mj_f, out=sums[8, sub])
        np.matmul(ones, wg, out=sums[9, sub])
        np.matmul(ones, mj_r, out=sums[10, sub])
    # ---- per element: rotate the node sums by theta1 (front) and A (rear). The tau sums carry
    # the minus sign of the expm1 form. Front: cos theta = cos1 cos d + sin1 sin d,
    # sin theta = sin1 cos d - cos1 sin d; rear: cos theta = cA cos e - sA sin e,
    # sin theta = sA cos e + cA sin e; cos = 1 - (1 - cos).
    g_sin, g_vers, t_sin, t_vers, g_sin_r, g_vers_r, t_sin_r, t_vers_r, t_sum, g_sum, t_sum_r = sums
    u = k_rn * (g_sum - g_vers) + t_sin  # sum w (sigma cos d - tau sin d)
    v = k_rn * g_sin + (t_vers - t_sum)  # sum w (sigma sin d + tau cos d)
    load_f, pull_f = cos1 * u + sin1 * v, cos1 * v - sin1 * u
    u = k_rn * (g_sum - g_vers_r) - t_sin_r  # sum w (sigma cos e + tau sin e)
    v = (t_vers_r - t_sum_r) - k_rn * g_sin_r  # sum w (tau cos e - sigma sin e)
    load_r, pull_r = cos_a * u + sin_a * v, cos_a * v - sin_a * u
    rb = radius_m * width_m
    # Wong & Reece 1967: W = R b int (sigma cos + tau sin), DP = R b int (tau cos - sigma sin),
    # T = R^2 b int tau; each region's sum times its span (the substitution's Jacobian).
    np.multiply(rb, span_f * load_f + span_r * load_r, out=out[0])
    np.multiply(rb, span_f * pull_f + span_r * pull_r, out=out[1])
    np.multiply(-rb * (shear_radius_m if grousered else radius_m), span_f * t_sum + span_r * t_sum_r, out=out[2])
