"""Small QP solvers behind one interface, for the condensed MPC problems.

Every solver solves::

    minimise   0.5 z' H z + g' z
    subject to lb_z <= z <= ub_z          (box on the variables)
               lb_a <= A z <= ub_a        (general rows)

with the size and the constraint matrix ``A`` fixed at construction (in ddmpc's MPCs the
rows are input changes, whose coefficients never change), so set-up happens once and each
step only passes new numbers (OSQP's set-up/update/solve life cycle).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ddmpc.control.base import SolveStatus

__all__ = ["QpResult", "QpSolver", "DaqpSolver", "OsqpSolver", "make_qp_solver", "QP_SOLVERS", "daqp_build",
           "build_from_wheel_metadata"]


def daqp_build() -> str:
    """Where the installed DAQP's C was compiled, from its wheel's tag: ``"built here"`` (a
    wheel built on this machine, as ``make``'s set-up does with ``-march=native``), ``"PyPI
    wheel"`` (a generic build: manylinux, macOS, Windows), ``"unknown"`` (no wheel metadata) or
    ``"not installed"``. The benchmarks print it beside their timings: the QP's factor update is
    most of a controller step."""
    import importlib.metadata

    try:
        wheel = importlib.metadata.distribution("daqp").read_text("WHEEL") or ""
    except importlib.metadata.PackageNotFoundError:
        return "not installed"
    return build_from_wheel_metadata(wheel)


def build_from_wheel_metadata(wheel: str) -> str:
    """:func:`daqp_build` from the text of a wheel's ``WHEEL`` file: its first ``Tag``, a
    platform tag of PyPI's portable kinds (manylinux, musllinux, macOS, Windows) read as PyPI's."""
    tags = [line.split(":", 1)[1].strip() for line in wheel.splitlines() if line.startswith("Tag:")]
    if not tags:
        return "unknown"
    generic = any(part in tags[0] for part in ("manylinux", "musllinux", "macosx", "win"))
    return f"{'PyPI wheel' if generic else 'built here'} ({tags[0]})"


@dataclass
class QpResult:
    """Solution ``z`` ``(n,)``, a :class:`SolveStatus` and the iteration count."""

    z: np.ndarray
    status: SolveStatus
    iterations: int


class QpSolver(ABC):
    """A QP of ``n`` variables and the fixed general rows ``a`` ``(m, n)``, set up once;
    optionally ``n_soft`` further rows whose coefficients change every call and which may be
    violated at a cost (soft constraints, lower bounds only)."""

    name = "qp"

    def __init__(self, n: int, a: np.ndarray, n_soft: int = 0) -> None:
        self.n, self.m = n, a.shape[0]
        self.a = np.ascontiguousarray(a, dtype=float)
        self.n_soft = n_soft

    @abstractmethod
    def solve(self, h, g, lb_a, ub_a, lb_z, ub_z, soft_a=None, soft_lb=None) -> QpResult:
        """Solve; ``h`` ``(n, n)`` symmetric positive definite; ``soft_a`` ``(n_soft, n)``."""

    def reset(self) -> None:
        """Forget the warm start."""


class DaqpSolver(QpSolver):
    """DAQP, a dual active-set solver for small dense QPs.

    One ``daqp.Model`` workspace is set up on the first call; later calls ``update`` the
    numbers and solve warm from the previous active set (the MPC's active set moves little
    from one step to the next: about 1.5 iterations a step on the fast sine, against 35 cold).
    """

    name = "daqp"

    def __init__(self, n: int, a: np.ndarray, n_soft: int = 0) -> None:
        super().__init__(n, a, n_soft)
        import daqp  # imported here so a missing optional solver fails only when chosen

        self._daqp = daqp
        self._model = None
        rows = n + self.m + n_soft
        self._upper = np.full(rows, 1e20)
        self._lower = np.empty(rows)
        self._sense = np.zeros(rows, dtype=np.int32)
        self._a_all = np.vstack([self.a, np.zeros((n_soft, n))])

    def reset(self):
        self._model = None

    def solve(self, h, g, lb_a, ub_a, lb_z, ub_z, soft_a=None, soft_lb=None):
        n, m = self.n, self.m
        self._upper[:n], self._upper[n:n + m] = ub_z, ub_a
        self._lower[:n], self._lower[n:n + m] = lb_z, lb_a
        if self.n_soft:
            self._a_all[m:] = soft_a
            self._lower[n + m:] = soft_lb
        if self._model is None:
            model = self._daqp.Model()
            self._sense[:] = 0
            self._sense[n + m:] = 8          # DAQP's soft constraints
            try:
                flag = model.setup(h, g, self._a_all, self._upper, self._lower, self._sense)
            except RuntimeError:
                flag = (-1,)
            if np.ndim(flag) and flag[0] < 0:     # e.g. a Hessian that is not positive definite
                return QpResult(np.zeros(n), SolveStatus.FAILED, 0)
            self._model = model              # only a model that was set up is kept: the next call sets up anew
        elif self.n_soft:
            self._model.update(H=h, f=g, A=self._a_all, bupper=self._upper, blower=self._lower)
        else:
            self._model.update(H=h, f=g, bupper=self._upper, blower=self._lower)
        x, _, exitflag, info = self._model.solve()
        if exitflag in (1, 2) and not np.all(np.isfinite(x)):
            exitflag = -100                  # "optimal" in overflowed numbers is no solution
        # exitflag 1 optimal, 2 soft-optimal; -1 infeasible; -4 iteration limit; others are errors
        if exitflag in (1, 2):
            status = SolveStatus.OK
        elif exitflag == -1:
            status = SolveStatus.INFEASIBLE
            self._model = None  # an infeasible working set is no warm start
        elif exitflag == -4:
            status = SolveStatus.MAX_ITER
        else:
            status = SolveStatus.FAILED
            self._model = None
        return QpResult(np.array(x, dtype=float), status, int(info["iterations"]))


class OsqpSolver(QpSolver):
    """OSQP on the dense condensed problem: set up on the first call, then update and warm-solve."""

    name = "osqp"

    def __init__(self, n: int, a: np.ndarray, n_soft: int = 0, eps: float = 1e-7) -> None:
        if n_soft:
            raise ValueError("controller.qp_solver: soft obstacle rows need 'daqp'")
        super().__init__(n, a)
        import osqp
        import scipy.sparse as sp

        self._osqp, self._sp, self._eps = osqp, sp, eps
        self._prob = None
        self._triu = np.triu_indices(n)
        self._a_full = np.vstack([np.eye(n), self.a])
        self._l = np.empty(n + self.m)
        self._u = np.empty(n + self.m)

    def reset(self):
        self._prob = None

    def solve(self, h, g, lb_a, ub_a, lb_z, ub_z, soft_a=None, soft_lb=None):
        n = self.n
        self._l[:n], self._l[n:] = lb_z, lb_a
        self._u[:n], self._u[n:] = ub_z, ub_a
        sp = self._sp
        # Dense sparsity pattern, so updates never change the structure.
        if self._prob is None:
            p = sp.csc_matrix((np.ones(len(self._triu[0])), self._triu), shape=(n, n))
            p.sort_indices()
            a_pat = sp.csc_matrix(np.ones_like(self._a_full))
            self._p_order = (p.indices, np.repeat(np.arange(n), np.diff(p.indptr)))
            self._a_order = (a_pat.indices, np.repeat(np.arange(n), np.diff(a_pat.indptr)))
            p = sp.csc_matrix((np.asarray(h)[self._p_order], p.indices, p.indptr), shape=(n, n))
            a_mat = sp.csc_matrix((self._a_full[self._a_order], a_pat.indices, a_pat.indptr),
                                  shape=self._a_full.shape)
            self._prob = self._osqp.OSQP()
            self._prob.setup(p, np.asarray(g, dtype=float), a_mat, self._l, self._u, verbose=False,
                             eps_abs=self._eps, eps_rel=self._eps, polishing=False, warm_starting=True,
                             max_iter=4000)
        else:
            self._prob.update(Px=np.asarray(h)[self._p_order], q=np.asarray(g, dtype=float), l=self._l, u=self._u)
        res = self._prob.solve(raise_error=False)
        sv = res.info.status_val
        st = self._osqp.SolverStatus
        if sv in (st.OSQP_SOLVED, st.OSQP_SOLVED_INACCURATE):
            status = SolveStatus.OK
        elif sv == st.OSQP_MAX_ITER_REACHED:
            status = SolveStatus.MAX_ITER
        elif sv in (st.OSQP_PRIMAL_INFEASIBLE, st.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            status = SolveStatus.INFEASIBLE
        else:
            status = SolveStatus.FAILED
        x = res.x if res.x is not None else np.full(n, np.nan)
        return QpResult(np.asarray(x, dtype=float), status, int(res.info.iter))


QP_SOLVERS = {"daqp": DaqpSolver, "osqp": OsqpSolver}


def make_qp_solver(name: str, n: int, a: np.ndarray, n_soft: int = 0) -> QpSolver:
    """Build the QP solver called ``name`` ('daqp' or 'osqp') for ``n`` variables, rows ``a``
    and ``n_soft`` soft rows."""
    try:
        cls = QP_SOLVERS[name]
    except KeyError:
        raise ValueError(f"controller.qp_solver: must be one of {', '.join(QP_SOLVERS)}, got {name!r}") from None
    return cls(n, a, n_soft)
