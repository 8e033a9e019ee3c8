"""Benchmark: jaxmpc's batched closed loop against the paper's stack, side by side.

The paper's stack is what the paper ran: a NumPy RK4 plant, scikit-learn's
``RandomForestRegressor.predict`` on one row per cost evaluation, inside the PyPI ``torczon``
package's ``solve``, one control step after another and one initial state after another. Both
stacks use the *same* fitted forest and the same learning data.

The paper's stack is slow (seconds per control step), so by default it is timed on a few
control steps of a few states and its time per step is multiplied by the number of control
steps of the full study (9 states x 400 controlled steps); ``--paper-steps`` sets how many
steps are timed and ``--full`` runs it completely. jaxmpc always runs the full study.

    python -m benchmarks.paper_stack [--out benchmarks] [--paper-steps 12] [--full]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import torczon as pypi_torczon

from jaxmpc.config import load_config
from jaxmpc.controller import make_controller
from jaxmpc.costs import economic_cost
from jaxmpc.experiment import (
    closed_loop_inputs,
    enable_x64,
    fit_surrogate,
    generate_learning_data,
    make_plant,
    run_closed_loop,
)
from jaxmpc.learning_set import build_learning_set
from jaxmpc.parameterisation import interpolation_matrix
from jaxmpc.surrogates import forest_predict

ROOT = Path(__file__).resolve().parent.parent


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


def paper_stack_steps(forest, config, x0, warmup_u, n_control_steps, seed=0):
    """Run the paper's stack for ``n_control_steps`` after the warm-up; returns s per step."""
    horizon, m = config.learning.horizon, config.learning.n_moments
    knots = config.controller.knots
    profile_matrix = interpolation_matrix(knots, horizon)
    lo, hi = np.full(len(knots), 0.049), np.full(len(knots), 0.449)
    np.random.seed(seed)
    x = np.asarray(x0, float)
    ys, us = [], []
    for u in warmup_u:
        ys.append(x[1])
        us.append(float(u))
        x = cstr_rk4(x, float(u))
    p = np.full(len(knots), 0.249)
    start = time.perf_counter()
    for _ in range(n_control_steps):
        ys.append(x[1])
        past = numpy_moments(np.array(ys[-horizon:]), m) + numpy_moments(
            np.array(us[-horizon:]), m)

        def cost(q, par):
            features = past + numpy_moments(profile_matrix @ q, m)
            return forest.predict(np.asarray(features)[None, :])[0]

        result = pypi_torczon.solve(cost, None, p, lo, hi, config.controller.n_starts,
                                    config.controller.n_iterations, 0.1)
        p = np.asarray(result.x)
        u = float(p[0])
        us.append(u)
        x = cstr_rk4(x, u)
    return (time.perf_counter() - start) / n_control_steps


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks"))
    parser.add_argument("--paper-steps", type=int, nargs=2, default=(12, 3),
                        metavar=("A", "B"),
                        help="control steps of the paper's stack to time per state, A and B")
    parser.add_argument("--paper-states", type=int, default=2,
                        help="initial states on which the paper's stack is timed")
    parser.add_argument("--full", action="store_true", help="run the paper's stack fully")
    args = parser.parse_args(argv)
    enable_x64()

    rows = []
    shared = {}
    for index, (setting, name) in enumerate((("A", "paper_dof2"), ("B", "paper_dof4"))):
        config = load_config(ROOT / "configs" / f"{name}.toml")
        plant = make_plant(config)
        key = (config.excitation, config.learning, config.surrogate)
        if key not in shared:  # both settings learn from the same data and forest
            y, u = generate_learning_data(plant, config, progress=False)
            lrn = config.learning
            ls = build_learning_set(y, u, lrn.horizon, economic_cost(lrn.alpha), lrn.n_moments)
            shared[key] = fit_surrogate(ls, config)
        fitted = shared[key]
        forest = fitted.reference.forests[0]
        forest.n_jobs = 1  # one-row predict: joblib threads only add overhead

        controller = make_controller(config.controller_settings(), forest_predict,
                                     plant.u_lo, plant.u_hi, plant.n_y)
        result, compile_s, run_s = run_closed_loop(plant, controller, fitted.params, config)
        n_states = result.y.shape[0]
        n_control = result.y.shape[1] - config.learning.horizon

        # One decision for one state, after compilation.
        x0s, warmup, keys = closed_loop_inputs(plant, config)
        decide = jax.jit(controller.decide)
        y_past = jnp.asarray(result.y[0, :config.learning.horizon])
        u_past = jnp.asarray(result.u[0, :config.learning.horizon])
        args_ = (fitted.params, y_past, u_past, controller.initial_guess(), keys[0])
        jax.block_until_ready(decide(*args_))
        start = time.perf_counter()
        repeats = 20
        for _ in range(repeats):
            jax.block_until_ready(decide(*args_))
        decision_s = (time.perf_counter() - start) / repeats

        # The paper's stack.
        paper_states = n_states if args.full else min(args.paper_states, n_states)
        paper_steps = n_control if args.full else min(args.paper_steps[index], n_control)
        per_step = [
            paper_stack_steps(forest, config, np.asarray(x0s[i]), np.asarray(warmup[i, :, 0]),
                              paper_steps, seed=i)
            for i in range(paper_states)
        ]
        paper_step_s = float(np.mean(per_step))
        paper_total_s = paper_step_s * n_control * n_states
        rows.append({
            "setting": setting,
            "config": name,
            "knots": list(config.controller.knots),
            "n_starts": config.controller.n_starts,
            "n_iterations": config.controller.n_iterations,
            "n_trees": config.surrogate.n_estimators,
            "states": n_states,
            "control_steps": n_control,
            "jaxmpc_compile_s": compile_s,
            "jaxmpc_closed_loop_s": run_s,
            "jaxmpc_s_per_batched_step": run_s / n_control,
            "jaxmpc_decision_one_state_ms": 1e3 * decision_s,
            "jaxmpc_evals_per_step": float(result.n_evals[0, config.learning.horizon:].mean()),
            "paper_s_per_step": paper_step_s,
            "paper_timed": f"{paper_states} states x {paper_steps} steps",
            "paper_closed_loop_s": paper_total_s,
            "paper_extrapolated": not args.full,
            "speedup": paper_total_s / run_s,
            "mean_y_6_10": float(result.y[:, 300:, 0].mean()),
        })
        print(json.dumps(rows[-1], indent=1))

    machine = f"{platform.processor() or platform.machine()}, {jax.device_count()} JAX " \
              f"device(s) ({jax.devices()[0].platform}), jax {jax.__version__}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "paper_stack.json").write_text(json.dumps({"machine": machine, "rows": rows},
                                                     indent=2))
    lines = [
        f"Machine: {machine}; 2 CPU cores.",
        "",
        "| setting | knots | starts x iters | trees | jaxmpc compile (s) | jaxmpc 9 states x "
        "400 steps (s) | jaxmpc one decision, one state (ms) | paper stack s / step / state | "
        "paper stack 9 x 400 (s) | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['setting']} | {r['knots']} | {r['n_starts']} x {r['n_iterations']} | "
            f"{r['n_trees']} | {r['jaxmpc_compile_s']:.1f} | {r['jaxmpc_closed_loop_s']:.2f} | "
            f"{r['jaxmpc_decision_one_state_ms']:.2f} | {r['paper_s_per_step']:.3f} "
            f"({r['paper_timed']}) | {r['paper_closed_loop_s']:.0f}"
            f"{' (extrapolated)' if r['paper_extrapolated'] else ''} | "
            f"**{r['speedup']:.0f}x** |"
        )
    (out / "paper_stack.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
