"""The benchmark suite: where time goes, from one cost evaluation to thousands of closed loops.

    python -m benchmarks [--out benchmarks] [--quick] [--only SECTION ...]

Sections (all numbers in ``results.json``; ``python -m reports`` renders them as the tables of
``benchmarks/results.md``):

* ``evaluation``: one cost evaluation — scikit-learn ``predict`` on one row, the JAX forest
  and the MLP ensemble, one row at a time (jit, latency) and in a batch (per row).
* ``decision``: one MPC decision for one state, the paper's settings A (``{0,10}``, 1 x 30)
  and B (``{0,5,10,20}``, 3 x 50): the paper's stack (PyPI torczon + scikit-learn) against
  jaxmpc's forest and MLP with the same Torczon budget, in this process (XLA on all cores)
  and in a subprocess pinned to one core (:mod:`benchmarks.latency`).
* ``closed_loop``: the batched closed loop, 9 states x 500 samples, both settings, both
  surrogates; compile and run separately, controlled state-steps per second, speed-up over
  the paper's stack measured in the same run (timed on a few steps, multiplied out).
* ``states``: time per controlled step against the number of initial states ``B``
  (setting A, 500 samples: 1, 9, 100 states at once, 1000 states in chunks of 100; forest
  and MLP; 10,000 states for the MLP), with XLA's memory accounting per compiled chunk.
* ``horizon``: time per controlled step against ``N`` in {50, 100, 200} (a forest fitted per
  ``N`` on the same record).

Peak host memory (``ru_maxrss``) is reported after each section. ``--quick`` shrinks every
size (a smoke test of the script, not a measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.bench import (
    ROOT,
    SETTINGS,
    Bench,
    machine_description,
    median_time,
    peak_rss_mb,
    with_sections,
)
from benchmarks.paper_stack import paper_stack_steps
from jaxmpc.config import ExperimentConfig
from jaxmpc.pipeline import build_scenarios, enable_x64, learning_data, prepare, train
from jaxmpc.closed_loop import batched_closed_loop, run_in_chunks
from jaxmpc.persistence import save_controller, write_text_atomic

def bench_evaluation(b: Bench) -> list[dict]:
    features = b.data.learning_set.features
    rng = np.random.default_rng(0)
    batch = features[rng.choice(len(features), 512 if b.quick else 4096)]
    one = jnp.asarray(batch[0])
    rows = []
    sk = b.forest.host_model.forests[0]
    sk.n_jobs = 1
    t_one = median_time(lambda: sk.predict(batch[:1]), 5 if b.quick else 50)
    t_batch = median_time(lambda: sk.predict(batch), 3)
    rows.append({"model": "scikit-learn forest predict", "one_row_us": 1e6 * t_one,
                 "batched_per_row_us": 1e6 * t_batch / len(batch)})
    for name, fitted in b.surrogates():
        single = jax.jit(lambda f, p=fitted: fitted.predict(fitted.params, f))
        batched = jax.jit(jax.vmap(lambda f, p=fitted: fitted.predict(fitted.params, f)))
        xb = jnp.asarray(batch)
        rows.append({"model": f"jaxmpc {name}",
                     "one_row_us": 1e6 * median_time(lambda: single(one), 20 if b.quick else 200),
                     "batched_per_row_us": 1e6 * median_time(lambda: batched(xb), 5) / len(batch)})
    rows[1].update(forest_walk_statistics(sk, batch, b.forest.params.depth,
                                          rows[1]["batched_per_row_us"]))
    return rows


def forest_walk_statistics(forest, rows: np.ndarray, depth: int, per_row_us: float) -> dict:
    """The lock-step walk visits ``trees x depth`` nodes per row; a row's own path through a
    tree is shorter. Their ratio bounds what any early exit could save."""
    n_trees = len(forest.estimators_)
    indicator, _ = forest.decision_path(rows.astype(np.float32))
    mean_path = indicator.nnz / rows.shape[0] / n_trees - 1.0  # internal nodes per tree
    return {"trees": n_trees, "levels_walked": depth, "mean_path_levels": mean_path,
            "ns_per_node_visit": 1e3 * per_row_us / (n_trees * depth)}


def bench_decision(b: Bench, paper: dict) -> list[dict]:
    """One decision for one state; the paper's stack per control step from ``paper``."""
    rows = []
    horizon = b.configs["A"].features.horizon
    y_past = jnp.asarray(b.data.y[200 - horizon + 1: 201])
    u_past = jnp.asarray(b.data.u[200 - horizon: 200])
    repeats = 5 if b.quick else 50
    saved = []
    with tempfile.TemporaryDirectory() as tmp:
        for setting in SETTINGS:
            row = {"setting": setting, "paper_stack_ms": 1e3 * paper[setting]["s_per_step"]}
            for name, fitted in b.surrogates():
                controller = b.controller(b.configs[setting], fitted)
                decide = jax.jit(controller.decide)
                args = (fitted.params, y_past, u_past, controller.initial_guess(),
                        jax.random.PRNGKey(0))
                row[f"{name}_ms"] = 1e3 * median_time(lambda: decide(*args), repeats)
                path = Path(tmp) / f"{setting}_{name}.npz"
                save_controller(path, controller, fitted.params)
                saved.append(f"{setting}_{name}={path}")
            rows.append(row)
        np.savez(Path(tmp) / "inputs.npz", y_past=np.asarray(y_past), u_past=np.asarray(u_past))
        # Pinning needs Linux's sched_setaffinity; elsewhere the 1-core columns stay NaN.
        pinned = (one_core_latency(saved, Path(tmp) / "inputs.npz", repeats)
                  if hasattr(os, "sched_setaffinity") else {})
    for row in rows:
        for name, _ in b.surrogates():
            row[f"{name}_1core_ms"] = pinned.get(f"{row['setting']}_{name}",
                                                 {}).get("ms", float("nan"))
        row["speedup_forest"] = row["paper_stack_ms"] / row["forest_ms"]
        row["speedup_forest_1core"] = row["paper_stack_ms"] / row["forest_1core_ms"]
    return rows


def one_core_latency(controllers: list[str], inputs: Path, repeats: int) -> dict:
    """Decision times (ms) of saved controllers in a subprocess pinned to core 0
    (:mod:`benchmarks.latency`)."""
    command = [sys.executable, "-m", "benchmarks.latency", "--worker", "--cores", "0",
               "--inputs",
               str(inputs), "--repeats", str(repeats), *controllers]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"pinned latency run failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def paper_stack_per_step(b: Bench) -> dict:
    """The paper's stack: seconds per control step, timed on a few steps of two states."""
    out = {}
    for setting, config in b.configs.items():
        scenarios = build_scenarios(prepare(config))
        n_steps = 2 if b.quick else (8 if setting == "A" else 2)
        sk = b.forest.host_model.forests[0]
        sk.n_jobs = 1
        per_step = [paper_stack_steps(sk, config, np.asarray(scenarios.x0s[i]),
                                      np.asarray(scenarios.warmup[i, :, 0]), n_steps, seed=i)
                    for i in range(2)]
        out[setting] = {"s_per_step": float(np.mean(per_step)), "timed": f"2 states x {n_steps}"}
    return out


def time_closed_loop(b: Bench, config: ExperimentConfig, fitted, x0s, warmup, keys, n_steps: int,
                     chunk: int | None = None) -> dict:
    """Compile, then run all scenarios (``chunk`` at a time if given: one compilation)."""
    controller = b.controller(config, fitted)
    run = batched_closed_loop(b.plant, controller, n_steps, cost=prepare(config).cost)
    chunk = min(chunk or x0s.shape[0], x0s.shape[0])
    start = time.perf_counter()
    compiled = run.compile(fitted.params, x0s[:chunk], warmup[:chunk], keys[:chunk])
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    result = run_in_chunks(compiled, fitted.params, x0s, warmup, keys, chunk_size=chunk)
    run_s = time.perf_counter() - start
    n_control = n_steps - controller.settings.horizon
    return {"states": int(x0s.shape[0]), "chunk": chunk, "samples": n_steps,
            "controlled_steps": n_control,
            "compile_s": compile_s, "run_s": run_s,
            "ms_per_controlled_step": 1e3 * run_s / n_control,
            "state_steps_per_s": x0s.shape[0] * n_control / run_s,
            "evals_per_decision": float(np.asarray(result.n_evals)[0, -1]),
            "xla_memory_mb": (compiled.memory_bytes or 0) / 2**20,
            "mean_y_last_40pc": float(np.asarray(result.y)[:, int(0.6 * n_steps):, 0].mean()),
            "devices": run.n_devices}


def bench_closed_loop(b: Bench, paper: dict) -> list[dict]:
    rows = []
    for setting, config in b.configs.items():
        scenarios = build_scenarios(prepare(config))
        for name, fitted in b.surrogates():
            row = time_closed_loop(b, config, fitted, scenarios.x0s, scenarios.warmup,
                                   scenarios.keys, b.n_steps)
            paper_total = paper[setting]["s_per_step"] * row["controlled_steps"] * row["states"]
            rows.append({"setting": setting, "surrogate": name, **row,
                         "paper_stack_s": paper_total, "speedup": paper_total / row["run_s"]})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def scenario_inputs(b: Bench, setting: str, n: int):
    """``n`` initial states drawn from the box spanned by the 9 reference states."""
    config = b.configs[setting]
    states = config.closed_loop.scenario_states(b.setup.spec)
    draw = with_sections(config, closed_loop=dict(
        initial_states=[], n_random_states=n, state_lo=states.min(0).tolist(),
        state_hi=states.max(0).tolist()))
    s = build_scenarios(prepare(draw))
    return s.x0s, s.warmup, s.keys


def bench_states(b: Bench) -> list[dict]:
    """Setting A, 500 samples: 1, 9, 100 states at once, 1000 states (and 10,000 for the MLP)
    in chunks of 100: one compilation, memory bounded by the chunk (a batch runs the vmapped
    adaptive plant solve in lock-step, paying for its stiffest scenario at every sample)."""
    rows = []
    sizes = [(1, None), (9, None), (100, None), (1000, 100)]
    extra = {"mlp": [(10000, 100)]}  # the MLP path alone goes to 10,000 states
    if b.quick:
        sizes, extra = [(1, None), (4, 2)], {"mlp": [(6, 3)]}
    for name, fitted in b.surrogates():
        for n, chunk in sizes + extra.get(name, []):
            row = time_closed_loop(b, b.configs["A"], fitted, *scenario_inputs(b, "A", n),
                                   b.n_steps, chunk)
            rows.append({"surrogate": name, **row})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def bench_horizon(b: Bench) -> list[dict]:
    rows = []
    horizons = [10, 20] if b.quick else [50, 100, 200]
    base = b.configs["A"]
    for horizon in horizons:
        knots = [k for k in base.controller.profile.knots if k < horizon]
        config = with_sections(base, features=dict(horizon=horizon),
                               controller=dict(profile=dict(knots=knots)))
        setup = prepare(config)  # the same record, cut for this horizon
        fitted = train(setup, data=learning_data(setup, b.data.y, b.data.u)).fitted
        scenarios = build_scenarios(setup)
        n_steps = max(b.n_steps, horizon + (20 if b.quick else 300))
        row = time_closed_loop(b, config, fitted, scenarios.x0s, scenarios.warmup,
                               scenarios.keys, n_steps)
        rows.append({"horizon": horizon, "forest_depth": fitted.params.depth, **row})
        print(json.dumps(rows[-1]), flush=True)
    return rows


SECTIONS = ("evaluation", "decision", "closed_loop", "states", "horizon")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks"))
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--only", nargs="*", choices=SECTIONS, default=list(SECTIONS))
    args = parser.parse_args(argv)
    enable_x64()
    results = {
        "command": " ".join(["python -m benchmarks", *(argv if argv is not None else sys.argv[1:])]),
        "machine": machine_description(),
        "date": time.strftime("%Y-%m-%d"),
        "quick": args.quick,
        "peak_rss_mb": {},
    }
    b = Bench(args.quick)
    results["peak_rss_mb"]["setup"] = peak_rss_mb()
    paper = paper_stack_per_step(b) if {"decision", "closed_loop"} & set(args.only) else None
    results["paper_stack"] = paper
    for section in args.only:
        print(f"== {section}", flush=True)
        if section == "evaluation":
            results[section] = bench_evaluation(b)
        elif section == "decision":
            results[section] = bench_decision(b, paper)
        elif section == "closed_loop":
            results[section] = bench_closed_loop(b, paper)
        elif section == "states":
            results[section] = bench_states(b)
        elif section == "horizon":
            results[section] = bench_horizon(b)
        results["peak_rss_mb"][section] = peak_rss_mb()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "results.json", json.dumps(results, indent=2))
    print(f"wrote {out / 'results.json'}; python -m reports renders benchmarks/results.md "
          f"from it")
    return results
