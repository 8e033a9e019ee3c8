"""Economic DeePC: regularised data-enabled predictive control on cvxpy (the ``deepc`` extra,
``pip install "jaxmpc[deepc]"``), the method ``[controller] method = "deepc"``.

It is host-side: each decision is a convex QP that cvxpy compiles once and a maintained
solver solves, so it runs outside jit, one scenario and one decision at a time, in the same
scenarios, warm-up and scoring as the JAX methods ([`host_closed_loop`][jaxmpc.deepc.host_closed_loop]), and says so
(``ClosedLoopResult.n_evals`` counts QP solves).

DeePC (Coulson, Lygeros and Doerfler, "Data-enabled predictive control: in the shallows of
the DeePC", ECC 2019) predicts with the recorded trajectories themselves. From one record it
builds block-Hankel matrices of depth ``T_ini + N``, split into past rows ``U_p, Y_p``
(depth ``T_ini``) and future rows ``U_f, Y_f`` (depth ``N``); a decision solves over ``g``
(one weight per column), the plan ``p`` and a slack ``sigma_y``:

    min  c_y . Y_f g + c_u . u + lambda_g |g|^2 + lambda_y |sigma_y|^2
    s.t. U_p g = u_ini,  Y_p g = y_ini + sigma_y,  U_f g = u = A p,  lo <= p <= hi
         (and 1' g = 1 with ``affine``: the affine variant for a nonzero operating point)

where ``u = A p`` is the same input parameterisation as ours
([`InputProfile`][jaxmpc.parameterisation.InputProfile], one problem per phase of aligned blocks)
and ``c_y, c_u`` is the project's cost, linearised at the previous plan by ``jax.grad``
(exact for the CSTR's economic cost, which is linear in ``y``; a bilinear cost such as the
chemostat's productivity is linearised again around each solution, ``n_linearisations``
times a decision: sequential convex programming). On a linear plant with exact data the
fundamental lemma makes it the model-based linear MPC (``tests/test_peers.py``); on a
nonlinear plant it is an implicit linear model, regularised by ``lambda_g`` and ``lambda_y``.

Why cvxpy: the decision is a convex QP once the cost is linearised, and cvxpy states it as
written above, compiles it once with parameters (DPP) and hands it to a maintained solver
(Clarabel by default; OSQP works too). The condensed form's decision is a box QP in the
plan alone, which ``solver = "BVLS"`` solves without cvxpy, by scipy's active-set bounded
least squares. ``deepctools`` (CasADi) has tracking objectives only.

Size: a record of 50,000 samples gives about 50,000 columns. ``n_columns`` of them, evenly
spaced over the record, are kept: a decision of the full QP is then a QP of ``n_columns``
variables. The condensed form (``condensed = true``) eliminates ``g`` once, by the Woodbury
identity, at a cost linear in the columns, so it can keep every column of the record and
let the predictor grow with the data.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import (INFINITE_OK, NON_NEGATIVE, at_least, check_settings, described,
                            positive_int, setting)
from jaxmpc.costs import Cost
from jaxmpc.parameterisation import InputProfile


def _slack_weight(value, name, _):
    if not (value > 0):
        raise ValueError(f"{name} must be > 0 (inf: no slack); got {value!r}")


#: The solver of the condensed box QP without cvxpy: scipy's bounded-variable least squares.
BVLS = "BVLS"


def _cvxpy_solver(value, name, _):
    if value == BVLS:
        return
    solvers = cvxpy().installed_solvers()
    if value not in solvers:
        raise ValueError(f"{name} must be {BVLS!r} or one of {solvers}; got {value!r}")


@dataclasses.dataclass(frozen=True)
class DeePCSettings:
    """A DeePC controller's settings.

    Attributes:
        t_ini: past samples that fix the initial condition (``>= 1``).
        n_columns: Hankel columns kept, evenly spaced over the record (``>= 1``).
        lambda_g: the regularisation weight of ``|g|^2``.
        lambda_y: the weight of the output slack ``|sigma_y|^2`` (``inf``: no slack,
            ``Y_p g = y_ini`` exactly).
        input_weight: ``|u - u_ref|^2`` weight around the box centre (0 by default; it makes
            the known-answer test's optimum unique).
        n_linearisations: cost linearisations a decision (1 for a cost linear in ``y, u``).
        solver: a cvxpy solver name, or ``"BVLS"`` with ``condensed``: the condensed box QP
            solved as a bounded least-squares problem by scipy's active-set BVLS
            (``scipy.optimize.lsq_linear``), exact at the active set and without cvxpy's
            per-solve overhead (``tests/test_peers.py`` checks it against Clarabel).
        condensed: solve the decision over the plan alone ([`CondensedQP`][jaxmpc.deepc.CondensedQP]: the same
            optimum, a QP of ``n_knots n_u`` variables instead of ``n_columns``); needs
            ``lambda_g > 0`` and a finite ``lambda_y``. Its set-up costs
            ``O(n_columns (T_ini + N)^2)``, so every column of a long record can be kept.
        affine: add ``1' g = 1``, the affine constraint that is standard around a nonzero
            operating point of a nonlinear plant (Berberich et al., "Linear tracking MPC for
            nonlinear systems"): the prediction is then an affine, not a linear,
            combination of the recorded trajectories, so a constant offset needs no columns.
    """

    t_ini: int = setting(10, at_least(1))
    n_columns: int = setting(2000, at_least(1))
    lambda_g: float = setting(1.0, NON_NEGATIVE)
    lambda_y: float = setting(1e3, described("> 0 (inf: no slack)", _slack_weight),
                              INFINITE_OK)
    input_weight: float = setting(0.0, NON_NEGATIVE)
    n_linearisations: int = setting(1, at_least(1))
    solver: str = setting("CLARABEL", described("'BVLS' or a solver cvxpy has installed",
                                                _cvxpy_solver))
    condensed: bool = False
    affine: bool = False

    def __post_init__(self):
        check_settings(self)
        if self.condensed and not (self.lambda_g > 0 and np.isfinite(self.lambda_y)):
            raise ValueError(f"condensed needs lambda_g > 0 and a finite lambda_y; got "
                             f"lambda_g={self.lambda_g!r}, lambda_y={self.lambda_y!r}")
        if self.solver == BVLS and not self.condensed:
            raise ValueError(f"solver = {BVLS!r} solves the condensed box QP; set condensed = "
                             f"true or a cvxpy solver")


def cvxpy():
    """The cvxpy module; ``ValueError`` naming the extra when it is not installed."""
    try:
        import cvxpy as cp
    except ImportError as err:
        raise ValueError('controller.method = "deepc" needs cvxpy: pip install '
                         '"jaxmpc[deepc]"') from err
    return cp


def block_hankel(w, depth: int):
    """``(depth m, T - depth + 1)`` block-Hankel matrix of ``w: (T, m)``: column ``j`` is
    ``w[j..j+depth-1]`` stacked."""
    w = np.asarray(w, float)
    n_cols = w.shape[0] - depth + 1
    if n_cols < 1:
        raise ValueError(f"a record of {w.shape[0]} samples is shorter than the depth {depth}")
    return np.concatenate([w[i:i + n_cols].T for i in range(depth)], axis=0)


class DeePC:
    """A DeePC controller on one record (module docstring); `decide` is one decision."""

    def __init__(self, settings: DeePCSettings, y, u, profile: InputProfile, cost: Cost,
                 u_lo, u_hi):
        segments = (list(zip(y, u)) if isinstance(y, (list, tuple)) else [(y, u)])
        s, n = settings, profile.horizon
        self.settings, self.profile, self.cost = settings, profile, cost
        depth = s.t_ini + n
        blocks_u, blocks_y = [], []
        for y_seg, u_seg in segments:
            y_seg, u_seg = np.asarray(y_seg, float), np.asarray(u_seg, float)
            if y_seg.ndim != 2 or u_seg.ndim != 2 or y_seg.shape[0] != u_seg.shape[0]:
                raise ValueError(f"y and u must be (T, n_y) and (T, n_u) of one length; got "
                                 f"{y_seg.shape} and {u_seg.shape}")
            # Each sample pairs u[j] with the output it leads to, y[j+1] (a record's y[j] is
            # measured before u[j] is applied): the past rows are then u[k-T..k-1],
            # y[k-T+1..k], the observation's, and the future rows u[k..k+N-1], y[k+1..k+N],
            # the cost's.
            if y_seg.shape[0] - 1 >= depth:
                blocks_u.append(block_hankel(u_seg[:-1], depth))
                blocks_y.append(block_hankel(y_seg[1:], depth))
        if not blocks_u:
            longest = max(np.shape(y_seg)[0] for y_seg, _ in segments)
            raise ValueError(f"the record ({longest} samples) is shorter than t_ini + "
                             f"horizon + 1 = {depth + 1}")
        hu, hy = np.concatenate(blocks_u, axis=1), np.concatenate(blocks_y, axis=1)
        self.n_y, self.n_u, self.horizon = hy.shape[0] // depth, hu.shape[0] // depth, n
        total = hu.shape[1]
        columns = np.unique(np.linspace(0, total - 1, min(s.n_columns, total)).astype(int))
        hu, hy = hu[:, columns], hy[:, columns]
        cut_u, cut_y = s.t_ini * self.n_u, s.t_ini * self.n_y
        self.lo, self.hi = (np.asarray(b, float) for b in profile.box(u_lo, u_hi))
        self.u_centre = 0.5 * (np.asarray(u_lo, float) + np.asarray(u_hi, float))
        self.matrices = profile.matrices()  # (n_phases, N, n_knots)
        self.gradient = jax.jit(jax.grad(lambda y, u: cost(y, u), argnums=(0, 1)))
        u_p, y_p, u_f, y_f = hu[:cut_u], hy[:cut_y], hu[cut_u:], hy[cut_y:]
        centre = np.tile(self.u_centre, self.horizon)
        if s.condensed:
            kkt = condensed_kkt(s, u_p, y_p, u_f, y_f)  # the phases share it
            build = lambda lift: CondensedQP(s, kkt, y_p, y_f, lift, self.lo,  # noqa: E731
                                             self.hi, centre)
        else:
            build = lambda lift: FullQP(s, u_p, y_p, u_f, y_f, lift, self.lo,  # noqa: E731
                                        self.hi, centre)
        self._problems = [build(np.kron(m, np.eye(self.n_u))) for m in self.matrices]

    def decide(self, y_past, u_past, warm_p, phase: int = 0):
        """One decision from ``y_past: (>= T_ini, n_y)`` (``y[..k]``), ``u_past: (>= T_ini,
        n_u)`` (``u[..k-1]``) and the previous plan shifted, ``warm_p: (n_knots, n_u)`` (the
        linearisation point).

        Returns ``(u: (n_u,), p: (n_knots, n_u), ok: bool, seconds)``: ``ok`` is false when the
        solver did not reach an optimum (the caller keeps the last input)."""
        s, start = self.settings, time.perf_counter()
        problem = self._problems[phase]
        u_ini = np.asarray(u_past, float)[-s.t_ini:].reshape(-1)
        y_ini = np.asarray(y_past, float)[-s.t_ini:].reshape(-1)
        p = np.asarray(warm_p, float)
        y_plan = np.tile(np.asarray(y_past, float)[-1], (self.horizon, 1))
        ok = False
        for _ in range(s.n_linearisations):
            u_plan = self.matrices[phase] @ p
            c_y, c_u = self.gradient(jnp.asarray(y_plan), jnp.asarray(u_plan))
            solved, y_next = problem.solve(u_ini, y_ini, np.asarray(c_y).reshape(-1),
                                           np.asarray(c_u).reshape(-1))
            ok = solved is not None
            if not ok:
                break
            p = np.clip(solved, self.lo, self.hi).reshape(-1, self.n_u)
            y_plan = y_next.reshape(self.horizon, self.n_y)
        u = (self.matrices[phase] @ p)[0]
        return u, p, ok, time.perf_counter() - start


def _solved(problem, solver: str) -> bool:
    cp = cvxpy()
    try:
        problem.solve(solver=solver)
    except cp.error.SolverError:
        return False
    return problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


class FullQP:
    """The decision as written in the module docstring, over ``g``, ``p`` and the slack."""

    def __init__(self, s: DeePCSettings, u_p, y_p, u_f, y_f, lift, lo, hi, centre):
        cp = cvxpy()
        self.solver, self.y_f = s.solver, y_f
        self.g = cp.Variable(u_p.shape[1])
        self.p = cp.Variable(lift.shape[1])
        self.params = {"u_ini": cp.Parameter(u_p.shape[0]), "y_ini": cp.Parameter(y_p.shape[0]),
                       "c_y": cp.Parameter(y_f.shape[0]), "c_u": cp.Parameter(u_f.shape[0])}
        # u = A p, time-major like the Hankel rows: row (k, i) is sum_j A[k, j] p[j, i].
        g, u, params = self.g, lift @ self.p, self.params
        constraints = [u_p @ g == params["u_ini"], u_f @ g == u, self.p >= lo, self.p <= hi]
        if s.affine:
            constraints.append(cp.sum(g) == 1)
        objective = params["c_y"] @ (y_f @ g) + params["c_u"] @ u
        if np.isinf(s.lambda_y):
            constraints.append(y_p @ g == params["y_ini"])
        else:
            slack = cp.Variable(y_p.shape[0])
            constraints.append(y_p @ g == params["y_ini"] + slack)
            objective = objective + s.lambda_y * cp.sum_squares(slack)
        if s.lambda_g > 0:
            objective = objective + s.lambda_g * cp.sum_squares(g)
        if s.input_weight > 0:
            objective = objective + s.input_weight * cp.sum_squares(u - centre)
        self.problem = cp.Problem(cp.Minimize(objective), constraints)

    def solve(self, u_ini, y_ini, c_y, c_u):
        """The plan ``p`` (``None`` if the solve failed) and its predicted ``Y_f g``."""
        for name, value in (("u_ini", u_ini), ("y_ini", y_ini), ("c_y", c_y), ("c_u", c_u)):
            self.params[name].value = value
        if not _solved(self.problem, self.solver):
            return None, None
        return self.p.value, self.y_f @ self.g.value


class CondensedKKT(NamedTuple):
    """What the condensed decision of every phase shares ([`condensed_kkt`][jaxmpc.deepc.condensed_kkt]): the best
    ``g`` is ``gain_u u_ini + gain_plan u + g_one + e_c c_y + e_y y_ini`` for the input ``u``
    over the horizon (``g_one``: the affine constraint's share, zero without it), and
    ``hessian(X)`` is ``H X``, ``H = 2 (lambda_g I + lambda_y Y_p' Y_p)``."""

    lambda_g: float
    lambda_y: float
    y_p: np.ndarray
    gain_u: np.ndarray
    gain_plan: np.ndarray
    g_one: np.ndarray
    e_c: np.ndarray
    e_y: np.ndarray

    def hessian(self, x):
        """``H x`` for ``x: (n_columns, k)``, without forming the ``(n_columns, n_columns)``
        matrix."""
        return 2 * (self.lambda_g * x + self.lambda_y * self.y_p.T @ (self.y_p @ x))


def _solve_hessian(s: DeePCSettings, y_p, rhs):
    """``H^-1 rhs`` by the Woodbury identity: ``H`` is ``2 lambda_g I`` plus the rank-``T_ini
    n_y`` term ``2 lambda_y Y_p' Y_p``, so only a ``(T_ini n_y)``-square system is solved:
    ``H^-1 = (I - Y_p' (lambda_g / lambda_y I + Y_p Y_p')^-1 Y_p) / (2 lambda_g)``."""
    inner = s.lambda_g / s.lambda_y * np.eye(y_p.shape[0]) + y_p @ y_p.T
    return (rhs - y_p.T @ np.linalg.solve(inner, y_p @ rhs)) / (2 * s.lambda_g)


def condensed_kkt(s: DeePCSettings, u_p, y_p, u_f, y_f) -> CondensedKKT:
    """The KKT solution of the inner QP over ``g`` for a given input, once for all phases
    ([`CondensedQP`][jaxmpc.deepc.CondensedQP]): ``H`` is solved against every right-hand side together."""
    n_ini = u_p.shape[0]
    rows = [u_p, u_f] + ([np.ones((1, u_p.shape[1]))] if s.affine else [])
    constraint = np.concatenate(rows)  # A g = [u_ini; u (; 1)]
    n_a, n_yf = constraint.shape[0], y_f.shape[0]
    solved = _solve_hessian(s, y_p, np.concatenate([constraint.T, y_f.T, y_p.T], axis=1))
    h_inv_at, h_inv_yf, h_inv_yp = (solved[:, :n_a], solved[:, n_a:n_a + n_yf],
                                    solved[:, n_a + n_yf:])
    gain = h_inv_at @ np.linalg.pinv(constraint @ h_inv_at)  # g = gain b + E f
    # E = (gain A - I) H^-1 and f = Y_f' c_y - 2 lambda_y Y_p' y_ini.
    e_c = gain @ (constraint @ h_inv_yf) - h_inv_yf
    e_y = -2 * s.lambda_y * (gain @ (constraint @ h_inv_yp) - h_inv_yp)
    n_plan = u_f.shape[0]
    g_one = gain[:, n_ini + n_plan] if s.affine else np.zeros(gain.shape[0])
    return CondensedKKT(s.lambda_g, s.lambda_y, y_p, gain[:, :n_ini],
                        gain[:, n_ini:n_ini + n_plan], g_one, e_c, e_y)


class CondensedQP:
    """The same decision with ``g`` and the slack eliminated: a box QP over ``p`` alone.

    For a plan ``p``, the best ``g`` solves an equality-constrained QP (``U_p g = u_ini``,
    ``U_f g = A p``) with the Hessian ``H = 2 (lambda_g I + lambda_y Y_p' Y_p)``, positive
    definite for ``lambda_g > 0``: its KKT solution is affine in ``(u_ini, y_ini, c_y, p)``
    ([`condensed_kkt`][jaxmpc.deepc.condensed_kkt], shared by the phases), so the objective is a quadratic in ``p``
    whose Hessian depends on the data only. Everything but the linear term is computed once;
    a decision is then a QP of ``n_knots n_u`` variables (``tests/test_peers.py`` checks it
    against [`FullQP`][jaxmpc.deepc.FullQP])."""

    def __init__(self, s: DeePCSettings, kkt: CondensedKKT, y_p, y_f, lift, lo, hi, centre):
        self.solver = s.solver
        gain_p = kkt.gain_plan @ lift
        # The predicted outputs Y_f g of the best g, affine in (u_ini, p, c_y, y_ini): Y_f
        # times each of g's gains once, so that a decision reads (N n_y)-row matrices, not
        # the (n_columns)-row gains (with every column of a long record, reading those was
        # most of a decision's time).
        self.predict = (y_f @ kkt.gain_u, y_f @ gain_p, y_f @ kkt.g_one, y_f @ kkt.e_c,
                        y_f @ kkt.e_y)
        # 1/2 g'Hg + f'g + c_u' lift p with g = g0 + gain_p p (H gain_p once: (n_columns, n)).
        h_gain_p = kkt.hessian(gain_p)
        q = gain_p.T @ h_gain_p
        lin_u = h_gain_p.T @ kkt.gain_u
        lin_c = h_gain_p.T @ kkt.e_c + gain_p.T @ y_f.T
        lin_y = h_gain_p.T @ kkt.e_y - 2 * s.lambda_y * gain_p.T @ y_p.T
        self.linear = (lin_u, lin_c, lin_y, lift.T)
        self.offset = h_gain_p.T @ kkt.g_one
        if s.input_weight > 0:
            q = q + 2 * s.input_weight * lift.T @ lift
            self.offset = self.offset - 2 * s.input_weight * lift.T @ centre
        q = 0.5 * (q + q.T)
        if s.solver == BVLS:
            # 1/2 p'Qp + r'p = 1/2 |L'p + L^-1 r|^2 - const for Q = L L': a least-squares
            # problem in p over the box, one factorisation for every decision.
            try:
                self.chol = np.linalg.cholesky(q)
            except np.linalg.LinAlgError as err:
                raise ValueError("solver = 'BVLS' needs the condensed QP's Hessian to be "
                                 "positive definite; use a cvxpy solver") from err
            self.box = (np.asarray(lo, float), np.asarray(hi, float))
            return
        cp = cvxpy()
        self.p = cp.Variable(q.shape[0])
        self.r = cp.Parameter(q.shape[0])
        objective = 0.5 * cp.quad_form(self.p, cp.psd_wrap(q)) + self.r @ self.p
        self.problem = cp.Problem(cp.Minimize(objective), [self.p >= lo, self.p <= hi])

    def solve(self, u_ini, y_ini, c_y, c_u):
        """The plan ``p`` (``None`` if the solve failed) and its predicted ``Y_f g``."""
        lin_u, lin_c, lin_y, lift_t = self.linear
        r = lin_u @ u_ini + lin_c @ c_y + lin_y @ y_ini + lift_t @ c_u + self.offset
        if self.solver == BVLS:
            from scipy.linalg import solve_triangular
            from scipy.optimize import lsq_linear

            fit = lsq_linear(self.chol.T, -solve_triangular(self.chol, r, lower=True),
                             bounds=self.box, method="bvls")
            if fit.status < 1:  # -1: failed, 0: out of iterations
                return None, None
            p = fit.x
        else:
            self.r.value = r
            if not _solved(self.problem, self.solver):
                return None, None
            p = self.p.value
        y_u, y_p, y_one, y_c, y_y = self.predict
        return p, y_u @ u_ini + y_p @ p + y_one + y_c @ c_y + y_y @ y_ini


def deepc_closed_loop(plant, controller: DeePC, x0s, warmup_u, n_steps: int):
    """The closed loop of ``controller`` on ``plant`` from ``x0s: (B, n_x)``, with the same
    warm-up ``warmup_u: (B, N, n_u)`` as the data-driven loop (which also fills the past
    window), for ``n_steps`` samples in all.

    Returns a dict of ``y: (B, T, n_y)``, ``u: (B, T, n_u)``, ``failed: (B,)`` decisions whose
    solve failed (the last input was kept) and ``decision_s`` (seconds per decision)."""
    positive_int(n_steps, "n_steps")
    x = jnp.asarray(x0s)
    warmup_u = np.asarray(warmup_u, float)
    n_batch, horizon = warmup_u.shape[0], warmup_u.shape[1]
    step = jax.jit(jax.vmap(plant.step))
    output = jax.jit(jax.vmap(plant.output))
    ys, us = [], []
    for k in range(horizon):  # the warm-up, as the data-driven loop's
        ys.append(np.asarray(output(x)))
        us.append(warmup_u[:, k])
        x, _ = step(x, jnp.asarray(warmup_u[:, k]))
    plans = np.stack([controller.profile.initial_guess(plant.u_lo, plant.u_hi)] * n_batch)
    failed, seconds = np.zeros(n_batch, int), []
    failed_steps = np.zeros((n_batch, n_steps), bool)
    status = np.zeros(n_batch, np.int32)
    n_phases = controller.matrices.shape[0]
    shifts = controller.profile.shifts()
    for k in range(horizon, n_steps):
        ys.append(np.asarray(output(x)))
        y_past, u_past = np.stack(ys[-horizon:], 1), np.stack(us[-horizon:], 1)
        phase = (k - horizon) % n_phases
        u_now = np.empty((n_batch, plant.n_u))
        for b in range(n_batch):
            u, p, ok, spent = controller.decide(y_past[b], u_past[b], plans[b], phase)
            seconds.append(spent)
            if ok:
                u_now[b], plans[b] = u, shifts[phase] @ p
            else:
                failed[b] += 1
                failed_steps[b, k] = True
                u_now[b], plans[b] = us[-1][b], shifts[phase] @ plans[b]
        us.append(u_now)
        x, step_status = step(x, jnp.asarray(u_now))
        status = np.maximum(status, np.asarray(step_status))
    return {"y": np.stack(ys, 1), "u": np.stack(us, 1), "failed": failed,
            "failed_steps": failed_steps, "plant_status": status,
            "decision_s": np.asarray(seconds)}


class DeePCController:
    """DeePC as a controller of the library: the receding-horizon attributes of
    [`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon] beside a host-side decision (``host = True``:
    it runs in [`host_closed_loop`][jaxmpc.deepc.host_closed_loop], not in the jitted loop). Its ``params`` are the
    [`DeePC`][jaxmpc.deepc.DeePC] built from the data."""

    host = True

    def __init__(self, profile: InputProfile, u_lo, u_hi, n_y: int):
        self.profile = profile
        self.u_lo = np.atleast_1d(np.asarray(u_lo, float))
        self.u_hi = np.atleast_1d(np.asarray(u_hi, float))
        self.n_y, self.n_u, self.horizon = int(n_y), int(self.u_lo.size), profile.horizon
        self.n_knots, self.n_phases = profile.n_knots, profile.n_phases
        self.n_features = 0

    def check_params(self, params) -> None:
        if not isinstance(params, DeePC):
            raise ValueError(f"params must be a DeePC built from the data; got "
                             f"{type(params).__name__}")


def host_closed_loop(plant, params: DeePC, x0s, warmup_u, n_steps: int, cost=None):
    """[`deepc_closed_loop`][jaxmpc.deepc.deepc_closed_loop] as a [`ClosedLoopResult`][jaxmpc.closed_loop.ClosedLoopResult] (NumPy
    arrays, a leading ``B`` axis): the states are not recorded (NaN), ``n_evals`` counts
    the QP solves of each decision, ``solver_status`` is 1 where a solve failed (the last
    input was kept), and the realised cost is scored as the jitted loop scores it."""
    from jaxmpc.closed_loop import ClosedLoopResult, realised_costs

    run = deepc_closed_loop(plant, params, x0s, warmup_u, n_steps)
    y, u = run["y"], run["u"]
    n_batch, horizon = y.shape[0], np.shape(warmup_u)[1]
    controlled = np.arange(n_steps) >= horizon
    failed_steps = run["failed_steps"]
    if cost is not None:
        realised = np.array(jax.vmap(lambda y, u: realised_costs(cost, y, u, horizon))(
            jnp.asarray(y), jnp.asarray(u)))
        realised[:, :horizon] = np.nan
    else:
        realised = np.full((n_batch, n_steps), np.nan)
    return ClosedLoopResult(
        x=np.full((n_batch, n_steps + 1, plant.n_x), np.nan), y=y, u=u,
        predicted_cost=np.full((n_batch, n_steps), np.nan),
        n_evals=np.broadcast_to(np.where(controlled, params.settings.n_linearisations, 0),
                                (n_batch, n_steps)).astype(np.int32),
        solver_status=failed_steps.astype(np.int32), plant_status=run["plant_status"],
        drift=np.zeros((n_batch, n_steps)), feature_drift=np.zeros((n_batch, n_steps, 0)),
        guarded=failed_steps.astype(bool), realised_cost=realised,
        trust_radius=np.ones((n_batch, n_steps)))
