"""The DeePC peer: regularised economic data-enabled predictive control on cvxpy.

DeePC (Coulson, Lygeros and Doerfler, "Data-enabled predictive control: in the shallows of
the DeePC", ECC 2019) predicts with the recorded trajectories themselves. From one record it
builds block-Hankel matrices of depth ``T_ini + N``, split into past rows ``U_p, Y_p``
(depth ``T_ini``) and future rows ``U_f, Y_f`` (depth ``N``); a decision solves over ``g``
(one weight per column), the plan ``p`` and a slack ``sigma_y``:

    min  c_y . Y_f g + c_u . u + lambda_g |g|^2 + lambda_y |sigma_y|^2
    s.t. U_p g = u_ini,  Y_p g = y_ini + sigma_y,  U_f g = u = A p,  lo <= p <= hi

where ``u = A p`` is the same input parameterisation as ours
(:class:`~jaxmpc.parameterisation.InputProfile`, one problem per phase of aligned blocks)
and ``c_y, c_u`` is the project's cost, linearised at the previous plan by ``jax.grad``
(exact for the CSTR's economic cost, which is linear in ``y``; a bilinear cost such as the
chemostat's productivity is linearised again around each solution, ``n_linearisations``
times a decision: sequential convex programming). On a linear plant with exact data the
fundamental lemma makes it the model-based linear MPC (``tests/test_peers.py``); on a
nonlinear plant it is an implicit linear model, regularised by ``lambda_g`` and ``lambda_y``.

Why cvxpy: the decision is a convex QP once the cost is linearised, and cvxpy states it as
written above, compiles it once with parameters (DPP) and hands it to a maintained solver
(Clarabel by default; OSQP works too). ``deepctools`` (CasADi) has tracking objectives only.

Size: a record of 50,000 samples gives about 50,000 columns. ``n_columns`` of them, evenly
spaced over the record, are kept: a decision is then a QP of ``n_columns`` variables.
"""

from __future__ import annotations

import dataclasses
import time

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import non_negative_number, positive_int
from jaxmpc.costs import Cost
from jaxmpc.parameterisation import InputProfile


@dataclasses.dataclass(frozen=True)
class DeePCSettings:
    """A DeePC controller's settings.

    Attributes:
        t_ini: past samples that fix the initial condition (``>= 1``).
        n_columns: Hankel columns kept, evenly spaced over the record (``>= 1``).
        lambda_g, lambda_y: the regularisation weights of ``|g|^2`` and ``|sigma_y|^2``
            (``lambda_y = inf``: no slack, ``Y_p g = y_ini`` exactly).
        input_weight: ``|u - u_ref|^2`` weight around the box centre (0 by default; it makes
            the known-answer test's optimum unique).
        n_linearisations: cost linearisations a decision (1 for a cost linear in ``y, u``).
        solver: a cvxpy solver name.
    """

    t_ini: int = 10
    n_columns: int = 2000
    lambda_g: float = 1.0
    lambda_y: float = 1e3
    input_weight: float = 0.0
    n_linearisations: int = 1
    solver: str = "CLARABEL"

    def __post_init__(self):
        positive_int(self.t_ini, "t_ini")
        positive_int(self.n_columns, "n_columns")
        non_negative_number(self.lambda_g, "lambda_g")
        if not (self.lambda_y > 0):
            raise ValueError(f"lambda_y must be > 0 (inf: no slack); got {self.lambda_y!r}")
        non_negative_number(self.input_weight, "input_weight")
        positive_int(self.n_linearisations, "n_linearisations")
        if self.solver not in cp.installed_solvers():
            raise ValueError(f"solver must be one of {cp.installed_solvers()}; got "
                             f"{self.solver!r}")


def block_hankel(w, depth: int):
    """``(depth m, T - depth + 1)`` block-Hankel matrix of ``w: (T, m)``: column ``j`` is
    ``w[j..j+depth-1]`` stacked."""
    w = np.asarray(w, float)
    n_cols = w.shape[0] - depth + 1
    if n_cols < 1:
        raise ValueError(f"a record of {w.shape[0]} samples is shorter than the depth {depth}")
    return np.concatenate([w[i:i + n_cols].T for i in range(depth)], axis=0)


class DeePC:
    """A DeePC controller on one record (module docstring); :meth:`decide` is one decision."""

    def __init__(self, settings: DeePCSettings, y, u, profile: InputProfile, cost: Cost,
                 u_lo, u_hi):
        y, u = np.asarray(y, float), np.asarray(u, float)
        if y.ndim != 2 or u.ndim != 2 or y.shape[0] != u.shape[0]:
            raise ValueError(f"y and u must be (T, n_y) and (T, n_u) of one length; got "
                             f"{y.shape} and {u.shape}")
        s, n = settings, profile.horizon
        self.settings, self.profile, self.cost = settings, profile, cost
        self.n_y, self.n_u, self.horizon = y.shape[1], u.shape[1], n
        # Each sample pairs u[j] with the output it leads to, y[j+1] (a record's y[j] is
        # measured before u[j] is applied): the past rows are then u[k-T..k-1], y[k-T+1..k],
        # the observation's, and the future rows u[k..k+N-1], y[k+1..k+N], the cost's.
        u, y = u[:-1], y[1:]
        depth = s.t_ini + n
        total = y.shape[0] - depth + 1
        if total < 1:
            raise ValueError(f"the record ({y.shape[0] + 1} samples) is shorter than t_ini + "
                             f"horizon + 1 = {depth + 1}")
        columns = np.unique(np.linspace(0, total - 1, min(s.n_columns, total)).astype(int))
        hu, hy = block_hankel(u, depth)[:, columns], block_hankel(y, depth)[:, columns]
        cut_u, cut_y = s.t_ini * self.n_u, s.t_ini * self.n_y
        self.lo, self.hi = (np.asarray(b, float) for b in profile.box(u_lo, u_hi))
        self.u_centre = 0.5 * (np.asarray(u_lo, float) + np.asarray(u_hi, float))
        self.matrices = profile.matrices()  # (n_phases, N, n_knots)
        self.gradient = jax.jit(jax.grad(lambda y, u: cost(y, u), argnums=(0, 1)))
        self._problems = [self._problem(hu[:cut_u], hy[:cut_y], hu[cut_u:], hy[cut_y:], m)
                          for m in self.matrices]

    def _problem(self, u_p, y_p, u_f, y_f, matrix):
        s, n_knots = self.settings, self.matrices.shape[2]
        g = cp.Variable(u_p.shape[1])
        p = cp.Variable(n_knots * self.n_u)
        params = {"u_ini": cp.Parameter(u_p.shape[0]), "y_ini": cp.Parameter(y_p.shape[0]),
                  "c_y": cp.Parameter(y_f.shape[0]), "c_u": cp.Parameter(u_f.shape[0])}
        # u = A p, time-major like the Hankel rows: row (k, i) is sum_j A[k, j] p[j, i].
        lift = np.kron(matrix, np.eye(self.n_u))
        u = lift @ p
        constraints = [u_p @ g == params["u_ini"], u_f @ g == u, p >= self.lo, p <= self.hi]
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
            centre = np.tile(self.u_centre, self.horizon)
            objective = objective + s.input_weight * cp.sum_squares(u - centre)
        problem = cp.Problem(cp.Minimize(objective), constraints)
        return problem, params, (g, p, u, y_f)

    def decide(self, y_past, u_past, warm_p, phase: int = 0):
        """One decision from ``y_past: (>= T_ini, n_y)`` (``y[..k]``), ``u_past: (>= T_ini,
        n_u)`` (``u[..k-1]``) and the previous plan shifted, ``warm_p: (n_knots, n_u)`` (the linearisation point).

        Returns ``(u: (n_u,), p: (n_knots, n_u), ok: bool, seconds)``: ``ok`` is false when the
        solver did not reach an optimum (the caller keeps the last input)."""
        s, start = self.settings, time.perf_counter()
        problem, params, (g, p_var, u_var, y_f) = self._problems[phase]
        params["u_ini"].value = np.asarray(u_past, float)[-s.t_ini:].reshape(-1)
        params["y_ini"].value = np.asarray(y_past, float)[-s.t_ini:].reshape(-1)
        p = np.asarray(warm_p, float)
        y_plan = np.tile(np.asarray(y_past, float)[-1], (self.horizon, 1))
        ok = False
        for _ in range(s.n_linearisations):
            u_plan = self.matrices[phase] @ p
            c_y, c_u = self.gradient(jnp.asarray(y_plan), jnp.asarray(u_plan))
            params["c_y"].value = np.asarray(c_y).reshape(-1)
            params["c_u"].value = np.asarray(c_u).reshape(-1)
            try:
                problem.solve(solver=s.solver)
            except cp.error.SolverError:
                break
            ok = problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
            if not ok:
                break
            p = np.clip(p_var.value.reshape(-1, self.n_u), self.lo.reshape(-1, self.n_u),
                        self.hi.reshape(-1, self.n_u))
            y_plan = (y_f @ g.value).reshape(self.horizon, self.n_y)
        u = (self.matrices[phase] @ p)[0]
        return u, p, ok, time.perf_counter() - start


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
                u_now[b], plans[b] = us[-1][b], shifts[phase] @ plans[b]
        us.append(u_now)
        x, _ = step(x, jnp.asarray(u_now))
    return {"y": np.stack(ys, 1), "u": np.stack(us, 1), "failed": failed,
            "decision_s": np.asarray(seconds)}
