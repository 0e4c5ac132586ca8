"""The C replay of the compiled controller step: ``ddmpc bench step``'s limit.

A controller's :class:`~ddmpc.control.compiled_step.CompiledStep` is recorded step by step (its
arguments, and the warm-start flags and the RTI's plan it held before each call), then the same
steps run again in C (``csrc/rti_replay.c``: the numba kernels' arithmetic written out, built
here with the machine's C compiler) against the same DAQP functions, each step timed in C. What
the compiled step costs beyond the replay is numba's dispatch and Python around it; what the
replay costs is the arithmetic and DAQP. The plans of both must agree (the benchmark prints the
largest difference).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["Recorder", "build_replay", "replay", "replay_unavailable"]

_SOURCE = Path(__file__).with_name("csrc") / "rti_replay.c"
# the numba kernels are compiled without floating-point contraction (no fused multiply-adds),
# so the replay is too: the same operations in the same order give the same plans
_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fPIC", "-shared")


def replay_unavailable() -> str:
    """Why the C replay cannot run here ('' when it can): no C compiler, or no compiled step."""
    from ddmpc.control.compiled_step import compiled_step_unavailable

    if shutil.which("cc") is None:
        return "no C compiler (cc) on this machine"
    return compiled_step_unavailable()


def build_replay(folder: str | Path) -> ctypes.CDLL:
    """Compile ``csrc/rti_replay.c`` into ``folder`` and load it (about a second)."""
    out = Path(folder) / "rti_replay.so"
    proc = subprocess.run(["cc", *_FLAGS, str(_SOURCE), "-o", str(out), "-lm"], capture_output=True, text=True,
                          timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"bench step: the C replay did not build: {proc.stderr.strip()[:500]}")
    lib = ctypes.CDLL(str(out))
    lib.replay.restype = ctypes.c_int
    return lib


class Recorder:
    """Records every call of ``compiled.step`` (a :class:`CompiledStep`): its arguments and the
    warm-start state it found, copies; the call itself is unchanged."""

    def __init__(self, compiled) -> None:
        self.compiled = compiled
        self.calls: list[tuple] = []
        self.plans: list[np.ndarray] = []
        self.results: list[tuple[int, int]] = []
        call = compiled.step

        def recorded(*args):
            before = (compiled.flags.copy(), compiled.guess.copy())
            out = call(*args)
            self.calls.append((tuple(np.array(a, copy=True) for a in args), before))
            self.plans.append(compiled.out_u.copy())
            self.results.append((int(out[0]), int(out[1])))
            return out

        compiled.step = recorded


def _ptr(a: np.ndarray, ctype=ctypes.c_double):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


def replay(lib: ctypes.CDLL, recorder: Recorder) -> dict:
    """Run the recorded steps in C. Returns ``times_s`` (per step), ``plans`` ``(steps, f, 2)``,
    ``statuses`` and ``iterations``, and ``max_plan_difference_mps`` against the recorded plans."""
    from ddmpc.control.compiled_step import DaqpWorkspace

    compiled = recorder.compiled
    calls = recorder.calls
    steps = len(calls)
    if not steps:
        raise ValueError("replay: no steps were recorded")
    for call in calls[1:]:       # the replay takes these once, from the first step
        if any(not np.array_equal(call[0][i], calls[0][0][i]) for i in (8, 9, 10, 11, 12)):
            raise ValueError("replay: the footprint, twist rows or parameters changed between the recorded steps")
    f = compiled.lin_u.shape[0]
    n = 2 * f
    (x0, xr, ur, last_u, q, r, rd, obstacles, offsets, twist_rows, twist_limits, params, iparams), _ = calls[0]
    n_twist = len(twist_limits)
    n_soft = int(iparams[2])
    per_circle = int(iparams[1])
    n_hard = compiled.qp_f[0].shape[0] - n_soft
    c = offsets.shape[0]
    m = n + n_hard + n_soft
    hard_rows = np.ascontiguousarray(compiled.qp_f[0][:n_hard])

    def stack(i, shape):
        return np.ascontiguousarray(np.stack([np.asarray(call[0][i], dtype=float).reshape(shape) for call in calls]))

    max_obs = max(1, max(len(call[0][7]) for call in calls))
    obs = np.zeros((steps, max_obs, 6))
    n_obs = np.zeros(steps, dtype=np.int32)
    for k, call in enumerate(calls):
        o = np.asarray(call[0][7], dtype=float).reshape(-1, 6)
        obs[k, :len(o)] = o
        n_obs[k] = len(o)
    flags_in = np.ascontiguousarray(np.stack([call[1][0] for call in calls]).astype(np.int64))
    guess_in = np.ascontiguousarray(np.stack([call[1][1] for call in calls]))
    arrays = dict(x0=stack(0, (3,)), xr=stack(1, (f + 1, 3)), ur=stack(2, (f, 2)), last_u=stack(3, (2,)),
                  q=stack(4, (f, 3)), r=stack(5, (f, 2)), rd=stack(6, (f, 2)))
    offsets = np.ascontiguousarray(offsets, dtype=float)
    twist_rows = np.ascontiguousarray(np.asarray(twist_rows, dtype=float).reshape(n_twist, n))
    twist_limits = np.ascontiguousarray(np.asarray(twist_limits, dtype=float).reshape(n_twist, 2))
    params = np.ascontiguousarray(params, dtype=float)
    iparams = np.ascontiguousarray(iparams, dtype=np.int64)
    fns = np.ascontiguousarray(compiled.fns, dtype=np.int64)
    # the replay's buffers: every array of csrc/rti_replay.c's Step, in doubles (generously)
    buf = np.zeros(n * n + 6 * n + 50 * f + (n_hard + n_soft) * n + 3 * m + 2 * per_circle + 12 * (f + 1) + 64)
    ibuf = np.zeros(m + 16, dtype=np.int32)
    work = np.zeros(ctypes.sizeof(DaqpWorkspace) // 8 + 1, dtype=np.int64)
    plans = np.zeros((steps, f, 2))
    statuses = np.zeros(steps, dtype=np.int32)
    iterations = np.zeros(steps, dtype=np.int32)
    times = np.zeros(steps)
    i64 = ctypes.c_int64
    lib.replay(steps, f, n_hard, n_twist, n_soft, c, per_circle, _ptr(hard_rows), _ptr(arrays["x0"]),
               _ptr(arrays["xr"]), _ptr(arrays["ur"]), _ptr(arrays["last_u"]), _ptr(arrays["q"]), _ptr(arrays["r"]),
               _ptr(arrays["rd"]), _ptr(n_obs, ctypes.c_int), _ptr(obs), max_obs, _ptr(flags_in, i64), _ptr(guess_in),
               _ptr(offsets), _ptr(twist_rows), _ptr(twist_limits), _ptr(params), _ptr(iparams, i64), _ptr(fns, i64),
               ctypes.c_long(ctypes.sizeof(DaqpWorkspace)), ctypes.c_long(DaqpWorkspace.sense.offset), _ptr(buf),
               _ptr(ibuf, ctypes.c_int), work.ctypes.data_as(ctypes.c_char_p), _ptr(plans), _ptr(statuses, ctypes.c_int),
               _ptr(iterations, ctypes.c_int), _ptr(times))
    recorded = np.stack(recorder.plans)
    agree = [(int(s), int(i)) for s, i in zip(statuses, iterations)] == recorder.results
    return {"times_s": times, "plans": plans, "statuses": statuses, "iterations": iterations,
            "max_plan_difference_mps": float(np.max(np.abs(plans - recorded))), "statuses_agree": agree}


def replay_in_scratch(recorder: Recorder) -> dict:
    """:func:`build_replay` in a temporary folder, :func:`replay`, the folder removed."""
    with tempfile.TemporaryDirectory(prefix="ddmpc-replay-") as folder:
        return replay(build_replay(folder), recorder)
