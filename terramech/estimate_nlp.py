"""The window estimator's NLP: the casadi model of a window of samples and its IPOPT solver.

:func:`_sample_functions` builds the per-sample residual, its Jacobians and the force prediction
(:func:`terramech.equations.contact_forces` with ``xp=casadi``); :func:`_window_solver` maps them
over a window and builds the robust least-squares NLP (see :mod:`terramech.estimate` for the
problem); :func:`_compiled` compiles them to C where a compiler is found.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi
import numpy as np

from .coordinates import C_INDEX, c_from_coordinate
from .equations import contact_forces
from .errors import TerramechError
from .estimation_space import _C1_PLUS_C2_MAX, _DIM, _N_MIN

__all__ = [
    "IPOPT_OPTIONS",
    "compiled_cache_dir",
    "jit_available",
]

class _SymbolicParameters:
    """Soil attributes for :func:`contact_forces` from estimation coordinates (Bekker, kc = 0).

    c1 is capped at ``0.99 - c2 s`` for the sample's slip: the NLP's constraint c1 + c2 <= 0.99
    holds at the solution but not at every IPOPT iterate, and theta_m past theta1 would put the
    zero of max(gap, 0)^n (a NaN derivative in n) inside the contact.
    """

    form = "bekker"

    def __init__(self, theta, slip, xp):
        self.kc = 0.0
        self.kphi = xp.exp(theta[0])  # k_eq = kc / b + kphi with kc = 0: k_eq at the probe width
        self.n0 = theta[1]
        # n0 + n1 |s| >= _N_MIN at this sample's slip (|s|: the skid branch's continuation,
        # terramech.equations): the box allows n0 = 0.1 with n1 = -0.5, and an IPOPT iterate may
        # go there; a non-positive exponent has no pressure law
        self.n1 = xp.fmax(theta[7], (_N_MIN - theta[1]) / xp.fmax(xp.fabs(slip), 1e-6))
        self.c = c_from_coordinate(theta[C_INDEX], xp)  # c = c_ref sinh(u)
        self.phi_rad = theta[3]
        self.K = xp.exp(theta[4])
        self.c1 = xp.fmin(theta[5], _C1_PLUS_C2_MAX - theta[6] * xp.fabs(slip))
        self.c2 = theta[6]


# Per-sample data column of the window NLP (one column per window slot).
_DATA = ("theta1_ref", "theta1_scale", "slip", "theta2_meas", "theta2_scale", "theta1_meas", "w_theta1",
         "sinkage_meas", "w_sinkage", "W", "DP", "T", *(f"A{i}" for i in range(9)), "k", "wt",
         "bias_z")  # bias_z: the thin-strip bias scale (m), read by the consider term only
_ND = len(_DATA)
_PAD = np.zeros(_ND)
_PAD[[0, 1, 2, 3, 4]] = (0.4, 0.01, 0.1, 0.1, 0.01)  # any valid contact; weight 0, latents pinned
_PAD[_DATA.index("k")] = 1.0


@lru_cache(maxsize=8)
def _sample_functions(radius_m: float, width_m: float, nodes: int, jit: bool = False,
                      shear_radius_m: float | None = None) -> dict[str, casadi.Function]:
    """Per-sample casadi Functions on the Wong-Reece model (SX, to be mapped over a window).

    A sample's latent true angles are theta1 = theta1_ref + theta1_scale xi and
    theta2 = theta2_meas + theta2_scale eta; its residual (whitened, 6 rows) is
    [A (y - h(theta1, s, theta2)); w_theta1 (theta1 - theta1_meas); w_z (R (1 - cos theta1) - z);
    (theta2 - theta2_meas) / sigma_theta2]. ``shear_radius_m``: a grousered wheel's R_s
    (:attr:`terramech.Wheel.shear_radius_m`, Ding et al. 2011), None for a smooth rim.
    """
    sym = casadi.SX.sym
    x, centre, scale = sym("x", _DIM), sym("centre", _DIM), sym("scale", _DIM)
    lat, d = sym("lat", 2), sym("d", _ND)
    col = {name: d[i] for i, name in enumerate(_DATA)}
    theta = centre + scale * x
    theta1 = col["theta1_ref"] + col["theta1_scale"] * lat[0]
    theta2 = col["theta2_meas"] + col["theta2_scale"] * lat[1]
    slip = col["slip"]
    h = casadi.vertcat(*contact_forces(theta1, slip, theta2, _SymbolicParameters(theta, slip, casadi), radius_m,
                                        width_m, casadi, nodes, shear_radius_m=shear_radius_m))
    A = casadi.reshape(d[_DATA.index("A0"):_DATA.index("A0") + 9], 3, 3)
    y = casadi.vertcat(col["W"], col["DP"], col["T"])
    e = casadi.vertcat(
        casadi.mtimes(A, y - h),  # forces, whitened with the slip noise folded in
        col["w_theta1"] * (theta1 - col["theta1_meas"]),  # camera theta1
        col["w_sinkage"] * (radius_m * (1.0 - casadi.cos(theta1)) - col["sinkage_meas"]),  # z = R (1 - cos t1)
        lat[1],  # camera theta2, (theta2 - theta2_meas) / sigma_theta2
    )
    k, wt = col["k"], col["wt"]
    d2 = casadi.dot(e, e)
    dist = casadi.sqrt(d2 + 1e-300)
    inside = dist <= k
    rho = casadi.if_else(inside, d2, 2.0 * k * dist - k * k)  # Huber 1964 on the Mahalanobis distance
    psi = casadi.if_else(inside, 1.0, k / dist)  # rho'(d^2): the IRLS weight
    pin = 1.0 - wt  # gated and empty slots: latents held at the measurement
    cost = wt * rho + pin * casadi.dot(lat, lat)
    Jx = casadi.jacobian(e, x)
    Jl = casadi.jacobian(e, lat)
    root = casadi.sqrt(wt * psi)
    Mx = root * Jx.T  # 8 x 6
    Ml = root * Jl  # 6 x 2
    B = casadi.mtimes(Mx, Ml)  # 8 x 2: cross block of the Gauss-Newton Hessian
    D = casadi.mtimes(Ml.T, Ml) + pin * casadi.DM.eye(2)
    args = [x, centre, scale, lat, d]
    f_cost = casadi.Function("cost", args, [cost])
    f_gn = casadi.Function("gn", args, [Mx, B[:, 0], B[:, 1], D[0, 0], D[0, 1], D[1, 1]])
    f_lin = casadi.Function("linear", args, [e, Jx, Jl])
    th, u = sym("theta", _DIM), sym("u", 3)
    h_th = casadi.vertcat(*contact_forces(u[0], u[1], u[2], _SymbolicParameters(th, u[1], casadi), radius_m,
                                           width_m, casadi, nodes, shear_radius_m=shear_radius_m))
    predict = casadi.Function("predict", [th, u], [h_th, casadi.jacobian(h_th, u)])
    out = {"cost": f_cost, "gn": f_gn, "linear": f_lin, "predict": predict}
    if jit:
        # the cost stays symbolic: IPOPT differentiates it, and a compiled library has no derivatives
        out.update({key: _compiled(out[key]) for key in ("gn", "linear", "predict")})
    return out


def compiled_cache_dir() -> Path:
    """Where the compiled model functions are kept (:func:`_compiled`): ``$TERRAMECH_CACHE_DIR``,
    else ``$XDG_CACHE_HOME/terramech``, else ``~/.cache/terramech``."""
    if os.environ.get("TERRAMECH_CACHE_DIR"):
        return Path(os.environ["TERRAMECH_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "terramech"


def _compiled(f: casadi.Function) -> casadi.Function:
    """``f`` as C (casadi code generation), compiled to a shared library by ``$CC`` (default
    ``cc``, ``-O1``) and loaded (:func:`casadi.external`); the library is kept in
    :func:`compiled_cache_dir` under a hash of the code and casadi's version, so a machine
    compiles each function once (about 10 s), not once per process. Values only: the library
    has no derivatives. The same numbers as ``f`` (the same expression graph, in C)."""
    gen = casadi.CodeGenerator(f"tm_{f.name()}", {"with_header": False})
    gen.add(f)
    source = gen.dump()
    key = hashlib.sha256((casadi.__version__ + source).encode()).hexdigest()[:20]
    library = compiled_cache_dir() / f"{f.name()}_{key}.so"
    try:
        if not library.exists():
            library.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
                c_file, so_file = Path(tmp) / "f.c", Path(tmp) / "f.so"
                c_file.write_text(source)
                subprocess.run([os.environ.get("CC", "cc"), "-O1", "-shared", "-fPIC", "-o", str(so_file),
                                str(c_file), "-lm"], check=True, capture_output=True, timeout=600)
                os.replace(so_file, library)  # atomic: a concurrent process sees all of it or none
        return casadi.external(f.name(), str(library))
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        raise TerramechError(f"jit=True: could not compile {f.name()!r} to {library.parent} "
                             f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); "
                             "use jit=False") from exc


@lru_cache(maxsize=8)
def jit_available(radius_m: float, width_m: float, nodes: int = 8) -> bool:
    """Can the model functions be compiled here (:func:`_compiled`: a C compiler, a writable
    cache)? Compiles them when not cached yet."""
    try:
        _sample_functions(float(radius_m), float(width_m), nodes, True)
    except TerramechError:
        return False
    return True


@lru_cache(maxsize=8)
def _window_solver(size: int, radius_m: float, width_m: float, nodes: int, options: tuple,
                   jit: bool = False, shear_radius_m: float | None = None) -> dict[str, Any]:
    """The window NLP for ``size`` samples, built once: data, weights and prior are parameters p.

    Variables: [x (8); xi (size); eta (size)]. The Hessian handed to IPOPT is the Gauss-Newton
    one (arrow-shaped: a dense 8 x 8 block, per-sample 2 x 2 latent blocks and their couplings).
    """
    fun = _sample_functions(radius_m, width_m, nodes, jit, shear_radius_m)
    mx = casadi.MX.sym
    x, xi, eta = mx("x", _DIM), mx("xi", 1, size), mx("eta", 1, size)
    w = casadi.vertcat(x, xi.T, eta.T)
    lat = casadi.vertcat(xi, eta)  # 2 x size
    centre, scale = mx("centre", _DIM), mx("scale", _DIM)
    data = mx("data", _ND, size)
    m, Up = mx("m", _DIM), mx("Up", _DIM, _DIM)
    p = casadi.vertcat(centre, scale, casadi.vec(data), m, casadi.vec(Up))
    prior_res = casadi.mtimes(Up, x - m)
    prior_cost = 0.5 * casadi.dot(prior_res, prior_res)
    cost_map = fun["cost"].map(size, "serial")
    f = 0.5 * casadi.sum2(cost_map(x, centre, scale, lat, data)) + prior_cost
    Mx, b1, b2, d11, d12, d22 = fun["gn"].map(size, "serial")(x, centre, scale, lat, data)
    hxx = casadi.mtimes(Mx, Mx.T) + casadi.mtimes(Up.T, Up)  # sum psi Jx' Jx + U' U
    hessian = casadi.blockcat([[hxx, b1, b2],
                               [b1.T, casadi.diag(d11.T), casadi.diag(d12.T)],
                               [b2.T, casadi.diag(d12.T), casadi.diag(d22.T)]])
    lam_f, lam_g = mx("lam_f"), mx("lam_g", 1)
    hess_fn = casadi.Function("hess_gn", [w, p, lam_f, lam_g], [casadi.triu(lam_f * hessian)])
    g = centre[5] + scale[5] * x[5] + centre[6] + scale[6] * x[6]  # c1 + c2 (linear: no Hessian term)
    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "error_on_fail": False,
            "hess_lag": hess_fn}
    opts.update(dict(options))
    solver = casadi.nlpsol(f"soil_window_{size}", "ipopt", {"x": w, "p": p, "f": f, "g": g}, opts)
    return {"solver": solver, "predict": _Buffered(fun["predict"].map(size, "serial")),
            "linear": _Buffered(fun["linear"].map(size, "serial")), "linear_one": fun["linear"]}


class _Buffered:
    """A casadi Function called through its buffer interface (:meth:`casadi.Function.buffer`):
    arguments copied into and results read from numpy arrays bound once, instead of a casadi DM
    per argument and result (converting the DMs of the window's Jacobians to numpy cost more than
    evaluating them compiled). Arguments broadcast to the input's shape (an (8,) column to every
    slot of a mapped (8, N) input); results are dense numpy arrays, new at each call, with the
    values ``f`` gives (structural zeros as 0)."""

    def __init__(self, f: casadi.Function):
        self.f = f
        self._buf, self._run = f.buffer()
        self._in = [np.zeros(f.size_in(i)[::-1]) for i in range(f.n_in())]  # (cols, rows): column-major
        self._res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._out = []
        for i in range(f.n_out()):
            rows, cols = f.size_out(i)
            sp = f.sparsity_out(i)
            r, c = (np.asarray(v, int) for v in sp.get_triplet())
            self._out.append((rows, cols, None if sp.is_dense() else c * rows + r))
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate(self._res):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self._in, args):
            a = np.asarray(a, float)
            dst.T[...] = (a[:, None] if a.ndim == 1 and dst.shape[0] > 1 and a.size == dst.shape[1]
                          else a.reshape(dst.T.shape))
        self._run()
        out = []
        for (rows, cols, index), res in zip(self._out, self._res):
            if index is None:
                flat = res.copy()
            else:
                flat = np.zeros(rows * cols)
                flat[index] = res
            out.append(np.ascontiguousarray(flat.reshape(cols, rows).T))  # the layout a DM's numpy copy has
        return out


#: IPOPT options of the window solve (Gauss-Newton Hessian given; see _window_solver).
IPOPT_OPTIONS = (
    ("ipopt.tol", 1e-4),
    ("ipopt.acceptable_tol", 1e-4),
    ("ipopt.max_iter", 80),
    ("ipopt.mu_init", 1e-4),
    ("ipopt.warm_start_init_point", "yes"),
    ("ipopt.warm_start_bound_push", 1e-6),
    ("ipopt.warm_start_mult_bound_push", 1e-6),
)
