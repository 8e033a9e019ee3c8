"""The paper's stack, for side-by-side timings: a NumPy RK4 plant, NumPy moment features, one
row per cost evaluation, inside the PyPI ``torczon`` package's ``solve``, one control step
after another (what the paper ran). :mod:`benchmarks.baseline` alternates it with jaxmpc on
the same model; :mod:`benchmarks.suite` uses it for its per-step estimate.
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple

import numpy as np
import torczon as pypi_torczon

from jaxmpc.parameterisation import interpolation_matrix

def numpy_moments(s: np.ndarray, m: int) -> list[float]:
    out = []
    for j in range(m):
        out.append(float(np.mean(np.diff(s, n=j))))
    return out


def cstr_rk4(x, u, tau=0.02):
    def f(x):
        r1 = 1e4 * x[0] ** 2 * np.exp(-1.0 / x[2])
        r2 = 400.0 * x[0] * np.exp(-0.55 / x[2])
        return np.array([1.0 - r1 - r2 - x[0], r1 - x[1], u - x[2]])

    k1 = f(x)
    k2 = f(x + 0.5 * tau * k1)
    k3 = f(x + 0.5 * tau * k2)
    k4 = f(x + tau * k3)
    x = x + tau / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    x[0] = max(x[0], 0.0)
    return x


class StackRun(NamedTuple):
    wall_s: float  # control steps only (the warm-up is not timed)
    cpu_s: float  # process CPU time over the same steps
    n_evals: int  # cost evaluations made by the searches
    n_steps: int


def paper_stack_run(evaluate: Callable, config, x0, warmup_u, n_control_steps: int,
                    seed: int = 0, u_lo: float = 0.049, u_hi: float = 0.449) -> StackRun:
    """Run the paper's stack for ``n_control_steps`` after the warm-up, evaluating the cost
    of one feature row with ``evaluate(row: (n_features,)) -> float``; every evaluation is
    counted."""
    horizon, m = config.features.horizon, config.features.n_moments
    knots = config.controller.profile.knots
    profile_matrix = interpolation_matrix(knots, horizon)
    lo, hi = np.full(len(knots), u_lo), np.full(len(knots), u_hi)
    np.random.seed(seed)
    x = np.asarray(x0, float)
    ys, us = [], []
    for u in warmup_u:
        ys.append(x[1])
        us.append(float(u))
        x = cstr_rk4(x, float(u))
    p = np.full(len(knots), 0.5 * (u_lo + u_hi))
    n_evals = 0
    search = config.controller.search
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(n_control_steps):
        ys.append(x[1])
        past = numpy_moments(np.array(ys[-horizon:]), m) + numpy_moments(
            np.array(us[-horizon:]), m)

        def cost(q, par):
            nonlocal n_evals
            n_evals += 1
            return evaluate(np.asarray(past + numpy_moments(profile_matrix @ q, m)))

        result = pypi_torczon.solve(cost, None, p, lo, hi, search.n_starts,
                                    search.n_iterations, 0.1)
        p = np.asarray(result.x)
        u = float(p[0])
        us.append(u)
        x = cstr_rk4(x, u)
    return StackRun(time.perf_counter() - wall, time.process_time() - cpu, n_evals,
                    n_control_steps)


def paper_stack_steps(forest, config, x0, warmup_u, n_control_steps, seed=0):
    """Seconds per control step of the paper's stack with scikit-learn's ``forest``."""
    run = paper_stack_run(lambda row: forest.predict(row[None, :])[0], config, x0, warmup_u,
                          n_control_steps, seed)
    return run.wall_s / n_control_steps
