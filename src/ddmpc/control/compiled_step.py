"""One compiled call per controller step: the LMPC's and the real-time NMPC's step in numba,
DAQP's C solver called from inside it.

The Python path of a step is several calls (the rollout, :func:`~ddmpc.control.condensing.condense`,
the obstacle rows, ``daqp.Model.update`` and ``solve``, :func:`~ddmpc.control.condensing.predict`,
the RTI's extra Gauss-Newton iterations), each paying Python's call and argument costs; at
N = 20 those cost ten times the arithmetic. :func:`rti_step` does all of it in one call: it
writes the condensed QP straight into the arrays a DAQP workspace points at and calls DAQP's
C functions (``setup_daqp_main``, ``daqp_update_ldp``, ``daqp_solve``) through their addresses,
so that nothing is allocated per step (DAQP allocates only when it is set up: the first step and
the step after an infeasible or failed QP, as ``daqp.Model`` does on the Python path).

The addresses are passed as integers and called through :func:`_c_call` intrinsics (an
``inttoptr`` and a call): a numba function that referenced ctypes function objects could not be
cached on disk, and start-up time relies on the cache (``ddmpc warmup``).

DAQP's structs are mirrored below from ``csrc/include/types.h`` and ``api.h`` of the versions in
:data:`DAQP_LAYOUT_VERSIONS` (sizes and offsets checked against the header with a C compiler, and
by a test against those numbers); any other version of DAQP keeps the Python path.
"""

from __future__ import annotations

import ctypes
import weakref

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ddmpc.control.condensing import (
    condense_into,
    condense_scratch,
    held_back,
    max_abs_difference,
    obstacle_rows_into,
    predict,
    shift_and_rollout,
)

__all__ = ["DAQP_LAYOUT_VERSIONS", "CompiledStep", "compiled_step_unavailable", "rti_step", "use_daqp_library"]

#: DAQP versions whose struct layout is mirrored here (checked against their headers)
DAQP_LAYOUT_VERSIONS = ("0.11.0",)

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double


class DaqpProblem(ctypes.Structure):
    """``DAQPProblem`` of ``types.h`` (80 bytes in 0.11.0)."""

    _fields_ = [("n", _I), ("m", _I), ("ms", _I), ("H", _P), ("f", _P), ("A", _P), ("bupper", _P),
                ("blower", _P), ("sense", _P), ("break_points", _P), ("nh", _I), ("problem_type", _I)]


class DaqpResult(ctypes.Structure):
    """``DAQPResult`` of ``api.h`` (64 bytes in 0.11.0)."""

    _fields_ = [("x", _P), ("lam", _P), ("fval", _D), ("soft_slack", _D), ("exitflag", _I), ("iter", _I),
                ("nodes", _I), ("solve_time", _D), ("setup_time", _D)]


class DaqpWorkspace(ctypes.Structure):
    """``DAQPWorkspace`` of ``types.h`` (328 bytes in 0.11.0), every field, so that its size
    (the memory handed to DAQP) and the offsets read here are the header's."""

    _fields_ = [("qp", _P), ("n", _I), ("m", _I), ("ms", _I), ("M", _P), ("dupper", _P), ("dlower", _P),
                ("Rinv", _P), ("v", _P), ("sense", _P), ("scaling", _P), ("RinvD", _P),
                ("x", _P), ("xold", _P), ("lam", _P), ("lam_star", _P), ("u", _P), ("fval", _D),
                ("L", _P), ("D", _P), ("xldl", _P), ("zldl", _P), ("reuse_ind", _I),
                ("WS", _P), ("n_active", _I), ("iterations", _I), ("sing_ind", _I),
                ("prox_mask", _P), ("n_prox", _I), ("soft_slack", _D), ("settings", _P),
                ("bnb", _P), ("outer_iter", _I), ("hierarchy", _P), ("avi", _P), ("eq", _P), ("timer", _P),
                ("Mu", _P), ("rho_ls", _P), ("rho_us", _P), ("w_ls", _P), ("w_us", _P), ("state", _I)]


# Word offsets the kernel writes and reads (compile-time constants of the kernel).
_PROB_INT_N, _PROB_INT_M, _PROB_INT_MS = 0, 1, 2                   # int32 words
_PROB_H = DaqpProblem.H.offset // 8                                  # int64 words (pointers)
_PROB_F = DaqpProblem.f.offset // 8
_PROB_A = DaqpProblem.A.offset // 8
_PROB_BU = DaqpProblem.bupper.offset // 8
_PROB_BL = DaqpProblem.blower.offset // 8
_PROB_SENSE = DaqpProblem.sense.offset // 8
_WORK_SENSE = DaqpWorkspace.sense.offset // 8
_RES_X = DaqpResult.x.offset // 8
_RES_LAM = DaqpResult.lam.offset // 8
_RES_EXITFLAG = DaqpResult.exitflag.offset // 4                      # int32 words
_RES_ITER = DaqpResult.iter.offset // 4

# DAQP's constants.h: what an update refreshes; DAQP's sense bit of a soft row
_UPDATE_RINV, _UPDATE_M, _UPDATE_V, _UPDATE_D, _UPDATE_SENSE = 1, 2, 4, 8, 16
_SENSE_SOFT = 8

#: the DAQP functions the kernel calls, in the order of the address array
_FUNCTIONS = ("free_daqp_workspace", "free_daqp_ldp", "allocate_daqp_settings", "setup_daqp_main",
              "daqp_update_ldp", "daqp_solve")
_FN_FREE_WS, _FN_FREE_LDP, _FN_ALLOC_SETTINGS, _FN_SETUP, _FN_UPDATE, _FN_SOLVE = range(6)

# SolveStatus codes (ddmpc.control.base)
_OK, _MAX_ITER, _INFEASIBLE, _FAILED = 0, 1, 2, 3
# flags: whether a DAQP model is set up (the warm start), whether the RTI has a plan to shift
_HAS_MODEL, _HAS_GUESS = 0, 1


# --- calling C through an address ------------------------------------------------------

def _emit_call(builder, ret, kinds, args):
    """Call ``args[0]`` (an address) with ``args[1:]``: ``p`` a pointer (from an integer),
    ``i`` a C int; ``ret`` None (void) or 'i'."""
    i8p = ir.IntType(8).as_pointer()
    i32 = ir.IntType(32)
    lltypes, values = [], []
    for kind, val in zip(kinds, args[1:]):
        if kind == "p":
            lltypes.append(i8p)
            values.append(builder.inttoptr(val, i8p))
        else:
            lltypes.append(i32)
            values.append(builder.trunc(val, i32) if val.type.width > 32 else val)
    fnty = ir.FunctionType(i32 if ret else ir.VoidType(), lltypes)
    return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), values)


@intrinsic
def _call_v_p(typingctx, fn, a):
    """``void fn(void *a)``"""
    def codegen(context, builder, sig, args):
        _emit_call(builder, None, "p", args)
        return context.get_dummy_value()
    return types.void(fn, a), codegen


@intrinsic
def _call_v_pp(typingctx, fn, a, b):
    """``void fn(void *a, void *b)``"""
    def codegen(context, builder, sig, args):
        _emit_call(builder, None, "pp", args)
        return context.get_dummy_value()
    return types.void(fn, a, b), codegen


@intrinsic
def _call_i_pppi(typingctx, fn, a, b, c, d):
    """``int fn(void *a, void *b, void *c, int d)``"""
    def codegen(context, builder, sig, args):
        return _emit_call(builder, "i", "pppi", args)
    return types.int32(fn, a, b, c, d), codegen


@intrinsic
def _call_i_ipp(typingctx, fn, a, b, c):
    """``int fn(int a, void *b, void *c)``"""
    def codegen(context, builder, sig, args):
        return _emit_call(builder, "i", "ipp", args)
    return types.int32(fn, a, b, c), codegen


# --- the QP through DAQP's C functions -------------------------------------------------

@nb.njit(cache=True)
def _daqp_setup(fns, prob, work, h, g, a_all, upper, lower, sense, n_soft, setup_time):
    """A fresh model, as ``daqp.Model()`` + ``setup`` do: free the previous workspace (DAQP's frees
    are no-ops on a zeroed one), zero it, default settings, set up on this step's numbers.
    Returns the setup's flag (< 0: failed, e.g. a Hessian that is not positive definite)."""
    _call_v_p(fns[_FN_FREE_WS], work.ctypes.data)
    _call_v_p(fns[_FN_FREE_LDP], work.ctypes.data)
    work[:] = 0
    _call_v_p(fns[_FN_ALLOC_SETTINGS], work.ctypes.data)
    n = h.shape[0]
    m = upper.shape[0]
    sense[:] = 0
    sense[m - n_soft:] = _SENSE_SOFT
    pi = prob.view(np.int32)
    pi[_PROB_INT_N] = n
    pi[_PROB_INT_M] = m
    pi[_PROB_INT_MS] = n
    prob[_PROB_H] = h.ctypes.data
    prob[_PROB_F] = g.ctypes.data
    prob[_PROB_A] = a_all.ctypes.data
    prob[_PROB_BU] = upper.ctypes.data
    prob[_PROB_BL] = lower.ctypes.data
    prob[_PROB_SENSE] = sense.ctypes.data
    flag = _call_i_pppi(fns[_FN_SETUP], prob.ctypes.data, work.ctypes.data, setup_time.ctypes.data, 0)
    if flag < 0:
        _call_v_p(fns[_FN_ALLOC_SETTINGS], work.ctypes.data)   # a failed setup frees the settings
    return flag


@nb.njit(cache=True)
def _daqp_solve(fns, prob, work, res, flags, h, g, a_all, upper, lower, sense, x, lam, n_soft, setup_time):
    """:meth:`ddmpc.control.qp.DaqpSolver.solve` on the numbers already in place: set up when there
    is no model, else update H, f, the bounds (and the soft rows' A) and solve warm from DAQP's
    own working set. Writes ``x``; returns ``(status code, iterations)``; drops the model (the warm
    start) after an infeasible or failed QP."""
    if flags[_HAS_MODEL] == 0:
        if _daqp_setup(fns, prob, work, h, g, a_all, upper, lower, sense, n_soft, setup_time) < 0:
            x[:] = 0.0
            return _FAILED, 0
        flags[_HAS_MODEL] = 1
    else:
        mask = _UPDATE_RINV | _UPDATE_V | _UPDATE_D | _UPDATE_SENSE
        if n_soft:
            mask |= _UPDATE_M
        prob[_PROB_SENSE] = work[_WORK_SENSE]       # the previous solve's working set: the warm start
        _call_i_ipp(fns[_FN_UPDATE], mask, work.ctypes.data, prob.ctypes.data)
    res[:] = 0
    res[_RES_X] = x.ctypes.data
    res[_RES_LAM] = lam.ctypes.data
    _call_v_pp(fns[_FN_SOLVE], res.ctypes.data, work.ctypes.data)
    ri = res.view(np.int32)
    exitflag = ri[_RES_EXITFLAG]
    iterations = ri[_RES_ITER]
    if exitflag == 1 or exitflag == 2:
        for i in range(x.shape[0]):
            if not np.isfinite(x[i]):
                exitflag = -100                    # "optimal" in overflowed numbers is no solution
                break
    if exitflag == 1 or exitflag == 2:
        return _OK, iterations
    if exitflag == -4:
        return _MAX_ITER, iterations
    flags[_HAS_MODEL] = 0                          # an infeasible or failed working set is no warm start
    return (_INFEASIBLE if exitflag == -1 else _FAILED), iterations


# --- the step --------------------------------------------------------------------------

@nb.njit(cache=True)
def _rollout(x0, u, dt, wheel_base, rk4, out):
    """The compiled twin of :func:`ddmpc.model.rollout`, in its order of operations (headings and
    positions as running sums from ``x0``), so that both paths see the same states."""
    f = u.shape[0]
    out[0, 0] = x0[0]
    out[0, 1] = x0[1]
    out[0, 2] = x0[2]
    s_th = 0.0
    s_x = 0.0
    s_y = 0.0
    for k in range(f):
        v = 0.5 * (u[k, 0] + u[k, 1])
        omega = (u[k, 1] - u[k, 0]) / wheel_base
        th0 = out[k, 2]
        s_th += dt * omega
        th1 = x0[2] + s_th
        if rk4:
            thm = th0 + 0.5 * dt * omega
            kv = dt / 6.0 * v
            s_x += kv * (np.cos(th0) + 4.0 * np.cos(thm) + np.cos(th1))
            s_y += kv * (np.sin(th0) + 4.0 * np.sin(thm) + np.sin(th1))
        else:
            s_x += dt * v * np.cos(th0)
            s_y += dt * v * np.sin(th0)
        out[k + 1, 0] = x0[0] + s_x
        out[k + 1, 1] = x0[1] + s_y
        out[k + 1, 2] = th1


@nb.njit(cache=True)
def _nonlinear_cost(x0, u, xr, ur, last_u, q, r, rd, dt, wheel_base, rk4, scratch_x):
    """:meth:`ddmpc.control.rti.RealTimeNmpc._nonlinear_cost`: the NMPC's cost of ``u`` on the
    nonlinear model from ``x0``."""
    _rollout(x0, u, dt, wheel_base, rk4, scratch_x)
    state = 0.0
    for k in range(u.shape[0]):
        for i in range(3):
            e = scratch_x[k + 1, i] - xr[k + 1, i]
            state += q[k, i] * e * e
    track = 0.0
    change = 0.0
    for k in range(u.shape[0]):
        for a in range(2):
            d = u[k, a] - ur[k, a]
            track += r[k, a] * d * d
            du = u[k, a] - (last_u[a] if k == 0 else u[k - 1, a])
            change += rd[k, a] * du * du
    return state + track + change


@nb.njit(cache=True)
def _solve_about(x0, xl, ul, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows, twist_limits, params,
                 iparams, h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec, scratch, taken, qp_f, qp_i, structs, fns,
                 flags, out_u, out_x):
    """One linearisation: condense about ``(xl, ul)`` (with the obstacle rows), solve the QP, map
    the solution to the plan ``out_u`` ``(f, 2)`` and its prediction ``out_x`` ``(f+1, 3)``, as
    :meth:`ddmpc.control.lmpc.LinearMpc._solve` does. Returns ``(status code, iterations)``."""
    dt, inv_l, umax, rate, reach, sep_cos = params[0], params[1], params[3], params[4], params[5], params[6]
    rk4, per_circle, n_soft = iparams[0] == 1, iparams[1], iparams[2]
    n = h.shape[0]
    n_twist = twist_limits.shape[0]
    a_all, upper, lower, x, lam, setup_time = qp_f
    sense = qp_i
    prob, work, res = structs
    condense_into(xl, ul, xr, ur, x0, last_u, q, r, rd, dt, inv_l, rk4, umax, rate,
                  h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec, scratch)
    # DaqpSolver's layout: bounds [z; rate rows; twist rows; soft rows], upper 1e20 on soft rows
    upper[:n] = ubz
    lower[:n] = lbz
    upper[n:2 * n] = uba
    lower[n:2 * n] = lba
    for j in range(n_twist):     # v and omega of the plan z + ul within their limits
        lin = 0.0
        for c in range(n):
            lin += twist_rows[j, c] * ul[c // 2, c % 2]
        upper[2 * n + j] = twist_limits[j, 1] - lin
        lower[2 * n + j] = twist_limits[j, 0] - lin
    if n_soft:
        m_hard = n + n_twist
        obstacle_rows_into(xl, offsets, obstacles, p_mat, b2, d_vec, f_vec, reach, a_all[m_hard:],
                           lower[n + m_hard:], per_circle, sep_cos, dt, taken[0], taken[1])
    status, iterations = _daqp_solve(fns, prob, work, res, flags, h, g, a_all, upper, lower, sense, x, lam, n_soft,
                                     setup_time)
    predict(x, x0, xl, p_mat, b2, d_vec, f_vec, out_x)
    for k in range(ul.shape[0]):
        out_u[k, 0] = ul[k, 0] + x[2 * k]
        out_u[k, 1] = ul[k, 1] + x[2 * k + 1]
    return status, iterations


@nb.njit(cache=True)
def rti_step(x0, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows, twist_limits, params, iparams,
             h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec, scratch, taken, qp_f, qp_i, structs, fns, flags,
             lin_u, lin_x, guess, trial_u, trial_x, cost_x, out_u, out_x):
    """One controller step of the LMPC (``iparams[3] == 0``: linearised about the reference) or
    of the real-time NMPC (``iparams[3] == 1``): the shifted previous plan rolled out from ``x0``,
    one QP, then up to ``iparams[4]`` Gauss-Newton iterations about the step's own plan while
    the plan still moves by ``params[7]`` or more and the nonlinear cost falls, exactly as
    :meth:`ddmpc.control.rti.RealTimeNmpc._solve`. Writes the plan ``out_u`` and the
    prediction ``out_x``; returns ``(status code, QP iterations of the step)``.

    ``params``: dt, 1/L, L, wheel bound, rate bound, obstacle reach, separation cosine, step tolerance;
    ``iparams``: rk4, rows per circle, soft rows, rti, extra iterations."""
    dt, wheel_base, umax, step_tol = params[0], params[2], params[3], params[7]
    rk4, rti, max_extra = iparams[0] == 1, iparams[3] == 1, iparams[4]
    f = lin_u.shape[0]
    if not rti:
        lin_x[:] = xr
        lin_u[:] = ur
    else:
        if flags[_HAS_GUESS] == 0:
            # first step: the feed-forward within the wheel bound, its first input repeated so
            # that the shift starts it at its first input (condensing.held_back, here in the kernel)
            for k in range(f):
                src = 0 if k == 0 else k - 1
                for a in range(2):
                    guess[k, a] = min(max(ur[src, a], -umax), umax)
        shift_and_rollout(guess, x0, dt, params[1], rk4, lin_u, lin_x)
    status, iterations = _solve_about(x0, lin_x, lin_u, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows,
                                      twist_limits, params, iparams, h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec,
                                      f_vec, scratch, taken, qp_f, qp_i, structs, fns, flags, out_u, out_x)
    if rti:
        cost = 0.0
        have_cost = False
        for _ in range(max_extra):
            if status == _INFEASIBLE or status == _FAILED or max_abs_difference(out_u, lin_u) < step_tol:
                break
            # Gauss-Newton has no globalisation: keep an iterate only if it lowers the nonlinear cost
            if not have_cost:
                cost = _nonlinear_cost(x0, out_u, xr, ur, last_u, q, r, rd, dt, wheel_base, rk4, cost_x)
                have_cost = True
            lin_u[:] = out_u
            _rollout(x0, lin_u, dt, wheel_base, rk4, lin_x)
            t_status, t_iterations = _solve_about(x0, lin_x, lin_u, xr, ur, last_u, q, r, rd, obstacles, offsets,
                                                  twist_rows, twist_limits, params, iparams, h, g, lbz, ubz, lba,
                                                  uba, p_mat, b2, d_vec, f_vec, scratch, taken, qp_f, qp_i, structs,
                                                  fns, flags, trial_u, trial_x)
            iterations += t_iterations
            if t_status == _INFEASIBLE or t_status == _FAILED:
                break
            t_cost = _nonlinear_cost(x0, trial_u, xr, ur, last_u, q, r, rd, dt, wheel_base, rk4, cost_x)
            if t_cost >= cost:
                break
            out_u[:] = trial_u
            out_x[:] = trial_x
            status, cost = t_status, t_cost
        if status == _INFEASIBLE or status == _FAILED:
            flags[_HAS_GUESS] = 0
        else:
            guess[:] = out_u
            flags[_HAS_GUESS] = 1
    return status, iterations


# --- availability and the buffers -----------------------------------------------------

def _daqp_version() -> str | None:
    try:
        import importlib.metadata

        return importlib.metadata.version("daqp")
    except Exception:      # not installed, or no metadata
        return None


_ADDRESSES: np.ndarray | None = None


def compiled_step_unavailable() -> str:
    """Why the compiled step cannot run here ('' when it can): DAQP missing, another version than
    those mirrored, or a symbol missing from its extension."""
    if _ADDRESSES is not None:
        return ""
    version = _daqp_version()
    if version is None:
        return "DAQP is not installed"
    if version not in DAQP_LAYOUT_VERSIONS:
        return f"DAQP {version} is not a version whose C structs are mirrored ({', '.join(DAQP_LAYOUT_VERSIONS)})"
    try:
        import daqp

        use_daqp_library(daqp.__file__)
    except (ImportError, OSError, AttributeError) as exc:
        return f"DAQP's C functions cannot be loaded: {exc}"
    return ""


def use_daqp_library(path: str) -> None:
    """Take DAQP's C functions for the compiled steps built from now on from the shared library
    at ``path`` (by default the installed ``daqp`` extension's): another build of the same DAQP
    version, e.g. its C sources compiled with other flags, to compare builds in one process
    (``examples/daqp_builds.py``). Raises OSError or AttributeError if it is not a DAQP library.
    The library must be the installed DAQP's version: its structs are those mirrored here, and a
    shared library does not say its version, so that is the caller's to know. (Workspaces are
    freed through the installed extension's functions: both free with the same libc.)"""
    global _ADDRESSES
    lib = ctypes.CDLL(path)
    _ADDRESSES = np.array([ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in _FUNCTIONS],
                          dtype=np.int64)


def _struct_words(struct) -> np.ndarray:
    """Zeroed, 8-byte aligned memory for a C struct, as int64 words (numpy owns it)."""
    return np.zeros(ctypes.sizeof(struct) // 8, dtype=np.int64)


def _free_daqp(work: np.ndarray) -> None:
    """The finaliser: DAQP's own frees of what its setup allocated (no-ops on a zeroed workspace)."""
    import daqp

    lib = ctypes.CDLL(daqp.__file__)
    lib.free_daqp_workspace(ctypes.c_void_p(work.ctypes.data))
    lib.free_daqp_ldp(ctypes.c_void_p(work.ctypes.data))
    work[:] = 0


class CompiledStep:
    """The buffers of :func:`rti_step` for one controller: the condensing workspace, DAQP's
    problem, workspace and result structs and the arrays they point at, the RTI's plans.

    ``hard_rows`` ``(m, n)`` are the fixed general rows (rate rows, then twist rows);
    ``n_soft`` soft rows follow them. Call :meth:`step`; :meth:`reset` forgets the warm starts.
    """

    def __init__(self, ws, hard_rows: np.ndarray, n_twist: int, n_soft: int) -> None:
        reason = compiled_step_unavailable()
        if reason:
            raise RuntimeError(reason)
        self.fns = _ADDRESSES
        self.ws = ws
        f = ws.p_mat.shape[0]
        n = 2 * f
        m = n + hard_rows.shape[0] + n_soft
        self.n_twist = n_twist
        a_all = np.zeros((hard_rows.shape[0] + n_soft, n))
        a_all[:hard_rows.shape[0]] = hard_rows
        upper = np.full(m, 1e20)
        self.qp_f = (a_all, upper, np.empty(m), np.zeros(n), np.zeros(m), np.zeros(1))
        self.qp_i = np.zeros(m, dtype=np.int32)
        self.structs = (_struct_words(DaqpProblem), _struct_words(DaqpWorkspace), _struct_words(DaqpResult))
        self.flags = np.zeros(2, dtype=np.int64)
        self.lin_u, self.lin_x = np.zeros((f, 2)), np.zeros((f + 1, 3))
        self.guess = np.zeros((f, 2))
        self.trial_u, self.trial_x = np.zeros((f, 2)), np.zeros((f + 1, 3))
        self.cost_x = np.zeros((f + 1, 3))       # the nonlinear cost's rollout
        self.scratch = condense_scratch(f)       # the condensing's and the obstacle rows' temporaries
        self.taken = np.zeros((2, 4))
        self.out_u, self.out_x = np.zeros((f, 2)), np.zeros((f + 1, 3))
        self.calls = 0                          # steps taken here: tests check the path really runs
        self._bind()
        weakref.finalize(self, _free_daqp, self.structs[1])

    def _bind(self) -> None:
        # the kernel's buffer arguments in one tuple, gathered once: two dozen attribute loads a
        # step otherwise
        ws = self.ws
        self._buffers = (ws.h, ws.g, ws.lbz, ws.ubz, ws.lba, ws.uba, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec,
                         self.scratch, self.taken, self.qp_f, self.qp_i, self.structs, self.fns, self.flags,
                         self.lin_u, self.lin_x, self.guess, self.trial_u, self.trial_x, self.cost_x, self.out_u,
                         self.out_x)

    def reset(self) -> None:
        """Forget the DAQP warm start and the RTI's plan (the next step sets DAQP up anew)."""
        self.flags[:] = 0

    def hold_guess(self) -> None:
        """The RTI's plan held back a period (its first input repeated): the next step, which
        shifts it, is at the same time as the last (:meth:`ddmpc.control.base.Controller.prepare`)."""
        if self.flags[_HAS_GUESS]:
            self.guess[:] = held_back(self.guess)

    def __getstate__(self):
        # DAQP's memory and the functions' addresses belong to this process and this object: a copy
        # (pickled to a worker, deep-copied) starts with no model and looks the addresses up again
        state = self.__dict__.copy()
        state["structs"] = tuple(np.zeros_like(s) for s in self.structs)
        state["flags"] = np.zeros_like(self.flags)
        del state["fns"], state["_buffers"]
        return state

    def __setstate__(self, state) -> None:
        reason = compiled_step_unavailable()
        if reason:
            raise RuntimeError(f"controller.compiled_step: {reason}")
        self.__dict__.update(state)
        self.fns = _ADDRESSES
        self._bind()
        weakref.finalize(self, _free_daqp, self.structs[1])

    def step(self, x0, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows, twist_limits, params, iparams):
        """:func:`rti_step` on these buffers; returns ``(status code, iterations)``, the plan in
        ``out_u`` and the prediction in ``out_x``."""
        self.calls += 1
        return rti_step(x0, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows, twist_limits, params, iparams,
                        *self._buffers)
