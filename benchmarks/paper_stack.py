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
from jaxmpc.experiment import (
    closed_loop_inputs,
    enable_x64,
    fit_surrogate,
    generate_learning_data,
    make_experiment_controller,
    prepare,
    run_closed_loop,
    windows_of,
)
from jaxmpc.parameterisation import interpolation_matrix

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
    horizon, m = config.features.horizon, config.features.n_moments
    knots = config.controller.profile.knots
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

        search = config.controller.search
        result = pypi_torczon.solve(cost, None, p, lo, hi, search.n_starts,
                                    search.n_iterations, 0.1)
        p = np.asarray(result.x)
        u = float(p[0])
        us.append(u)
        x = cstr_rk4(x, u)
    return (time.perf_counter() - start) / n_control_steps


CONFIGS = (  # (name, paper setting it is compared with)
    ("paper_dof2", "A"),
    ("paper_dof4", "B"),
    ("mlp_dof2", "A"),
    ("mlp_dof4", "B"),
    ("mlp_wide", "A"),
)


def time_decision(controller, params, result, keys, horizon, repeats=20) -> float:
    """Seconds for one decision of one state, after compilation."""
    decide = jax.jit(controller.decide)
    args = (params, jnp.asarray(result.y[0, :horizon]), jnp.asarray(result.u[0, :horizon]),
            controller.initial_guess(), keys[0])
    jax.block_until_ready(decide(*args))
    start = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(decide(*args))
    return (time.perf_counter() - start) / repeats


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks"))
    parser.add_argument("--paper-steps", type=int, nargs=2, default=(12, 3),
                        metavar=("A", "B"),
                        help="control steps of the paper's stack to time per state, A and B")
    parser.add_argument("--paper-states", type=int, default=2,
                        help="initial states on which the paper's stack is timed")
    parser.add_argument("--full", action="store_true", help="run the paper's stack fully")
    parser.add_argument("--configs", nargs="*", default=[name for name, _ in CONFIGS])
    args = parser.parse_args(argv)
    enable_x64()

    rows, data_cache, fit_cache, paper = [], {}, {}, {}
    for name, setting in CONFIGS:
        if name not in args.configs:
            continue
        config = load_config(ROOT / "configs" / f"{name}.toml")
        setup = prepare(config)
        plant = setup.plant
        data_key = repr((config.excitation, config.features, config.cost))
        if data_key not in data_cache:  # every config learns from the same record
            y, u = generate_learning_data(setup, progress=False)
            data_cache[data_key] = windows_of(setup, y, u)
        fit_key = (data_key, repr(config.surrogate))
        if fit_key not in fit_cache:
            fit_cache[fit_key] = fit_surrogate(data_cache[data_key], setup)
        fitted = fit_cache[fit_key]
        controller = make_experiment_controller(setup, fitted)
        result, compile_s, run_s = run_closed_loop(setup, controller, fitted.params)
        n_states = result.y.shape[0]
        horizon = config.features.horizon
        n_control = result.y.shape[1] - horizon
        scenarios = closed_loop_inputs(setup)
        x0s, warmup, keys = scenarios.x0s, scenarios.warmup, scenarios.keys
        decision_s = time_decision(controller, fitted.params, result, keys, horizon)

        if fitted.kind.name == "forest":  # the paper's stack on the same forest
            forest = fitted.reference.forests[0]
            forest.n_jobs = 1  # one-row predict: joblib threads only add overhead
            index = 0 if setting == "A" else 1
            paper_states = n_states if args.full else min(args.paper_states, n_states)
            paper_steps = n_control if args.full else min(args.paper_steps[index], n_control)
            per_step = [
                paper_stack_steps(forest, config, np.asarray(x0s[i]),
                                  np.asarray(warmup[i, :, 0]), paper_steps, seed=i)
                for i in range(paper_states)
            ]
            paper[setting] = {"s_per_step": float(np.mean(per_step)),
                              "timed": f"{paper_states} states x {paper_steps} steps",
                              "total_s": float(np.mean(per_step)) * n_control * n_states}
        reference = paper.get(setting)
        rows.append({
            "config": name,
            "setting": setting,
            "surrogate": fitted.kind.name,
            "solver": config.controller.search.solver,
            "knots": list(config.controller.profile.knots),
            "n_starts": config.controller.search.n_starts,
            "n_iterations": config.controller.search.n_iterations,
            "states": n_states,
            "control_steps": n_control,
            "fit_s": fitted.fit_s,
            "compile_s": compile_s,
            "closed_loop_s": run_s,
            "s_per_batched_step": run_s / n_control,
            "decision_one_state_ms": 1e3 * decision_s,
            "evals_per_step": float(result.n_evals[0, horizon:].mean()),
            "mean_y_6_10": float(result.y[:, 300:, 0].mean()),
            "paper_s_per_step": reference["s_per_step"] if reference else None,
            "paper_timed": reference["timed"] if reference else None,
            "paper_closed_loop_s": reference["total_s"] if reference else None,
            "paper_extrapolated": not args.full,
            "speedup": reference["total_s"] / run_s if reference else None,
        })
        print(json.dumps(rows[-1], indent=1), flush=True)

    machine = (f"{platform.processor() or platform.machine()}, {jax.device_count()} JAX "
               f"device(s) ({jax.devices()[0].platform}), jax {jax.__version__}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "paper_stack.json").write_text(json.dumps({"machine": machine, "rows": rows},
                                                     indent=2))
    lines = [
        f"Machine: {machine}; 2 CPU cores. 9 initial states x 500 samples (400 controlled).",
        "",
        "| config | surrogate, solver | knots | starts x iters | evals / step | fit (s) | "
        "compile (s) | closed loop, 9 states (s) | one decision, one state (ms) | "
        "paper stack s / step / state | paper stack, 9 states (s) | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper_cells = (f"{r['paper_s_per_step']:.3f} ({r['paper_timed']}) | "
                       f"{r['paper_closed_loop_s']:.0f}"
                       f"{' (extrapolated)' if r['paper_extrapolated'] else ''} | "
                       f"**{r['speedup']:.0f}x**") if r["speedup"] else "| |"
        lines.append(
            f"| {r['config']} | {r['surrogate']}, {r['solver']} | {r['knots']} | "
            f"{r['n_starts']} x {r['n_iterations']} | {r['evals_per_step']:.0f} | "
            f"{r['fit_s']:.1f} | {r['compile_s']:.1f} | {r['closed_loop_s']:.2f} | "
            f"{r['decision_one_state_ms']:.2f} | {paper_cells} |"
        )
    lines += ["", "Speed-ups compare with the paper's stack on the paper setting of the same knots "
              "(A: {0,10}, 1 x 30; B: {0,5,10,20}, 3 x 50), measured in the same run."]
    (out / "paper_stack.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
