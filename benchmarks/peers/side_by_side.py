"""Cost identification beside the peers a user would pick instead, on the same work.

    python -m benchmarks.peers.side_by_side [--config beyond_steady] [--seeds 9 10]
        [--methods deepc learned_dynamics] [--ours docs/results/beyond_steady_fast_seed_study.json]
        [--out benchmarks/peers/cstr.json]

For each data seed, every method gets the same plant samples (the config's excitation family
and seed, with as many samples as our setting uses in all, its iterative rounds included),
the same horizon, input box and input parameterisation, and is judged on the same
scenarios: the study's initial states, warm-up inputs, time span and windows
(:func:`jaxmpc.study.seeded_config`). Our setting's figures come from its committed study
artifact (``--ours``: the same config and seeds); the perfect-model yardstick from the
artifact's stored reference. Each peer's hyperparameters are chosen on a validation run
(another data seed and states drawn with another seed, never the evaluated ones) from a
grid recorded in the artifact. Time per decision is measured in the same process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.peers.deepc import DeePC, DeePCSettings, deepc_closed_loop
from benchmarks.peers.learned_dynamics import (
    NarxSettings,
    fit_narx,
    make_learned_dynamics_controller,
)
from jaxmpc.closed_loop import batched_closed_loop, use_cpu_cores
from jaxmpc.config import load_config
from jaxmpc.diagnostics import window_means
from jaxmpc.optimisers import Search
from jaxmpc.persistence import write_text_atomic
from jaxmpc.pipeline import build_scenarios, collect_data, prepare
from jaxmpc.study import seeded_config

ROOT = Path(__file__).resolve().parents[2]

#: The validation run that tunes each peer: a data seed and initial states nobody evaluates.
VALIDATION_SEED = 1000
VALIDATION_STATE_SEED = 77
VALIDATION_STATES = 4


def budget_of(ours: dict) -> int:
    """The plant samples our setting used per seed (its excitation and rounds together)."""
    variant = next(iter(ours["variants"].values()))
    return int(variant["max_plant_samples"])


def peer_setup(config_name: str, data_seed: int, n_samples: int, validation: bool = False):
    """The study's run of ``config_name`` on ``data_seed`` with ``n_samples`` of excitation
    (and, for validation, other initial states); no iterative rounds."""
    config = load_config(config_name)
    changes = {"excitation.n_samples": n_samples, "iterate.rounds": 0}
    if validation:
        changes |= {"study.spec_states": False, "study.n_random_states": VALIDATION_STATES,
                    "study.state_seed": VALIDATION_STATE_SEED}
    return prepare(seeded_config(config.with_values(changes), data_seed))


def n_steps_of(setup) -> int:
    """The closed loop's samples in all, its warm-up included."""
    return int(round(setup.config.closed_loop.t_final / setup.plant.tau))


def long_run_means(setup, y) -> np.ndarray:
    """Each scenario's mean of output 0 over the study's headline (last) window, ``(B,)``."""
    window = setup.config.closed_loop.windows[-1]
    return np.asarray([next(iter(m.values()))
                       for m in window_means(y, setup.plant.tau, [window])])


def run_deepc(setup, record, settings: DeePCSettings) -> dict:
    scenarios = build_scenarios(setup)
    deepc = DeePC(settings, record.y, record.u, setup.config.controller.profile, setup.cost,
                  setup.plant.u_lo, setup.plant.u_hi)
    n_steps = n_steps_of(setup)
    start = time.perf_counter()
    run = deepc_closed_loop(setup.plant, deepc, scenarios.x0s, scenarios.warmup, n_steps)
    return {"per_state": long_run_means(setup, run["y"]).tolist(),
            "failed_decisions": int(run["failed"].sum()),
            "ms_per_decision": float(np.median(run["decision_s"]) * 1e3),
            "wall_s": time.perf_counter() - start}


def run_learned_dynamics(setup, params, narx: NarxSettings, search: Search) -> dict:
    controller = make_learned_dynamics_controller(
        narx, setup.config.controller.profile, search, setup.cost, setup.plant.u_lo,
        setup.plant.u_hi, setup.plant.n_y)
    scenarios = build_scenarios(setup)
    n_steps = n_steps_of(setup)
    run = batched_closed_loop(setup.plant, controller, n_steps)
    start = time.perf_counter()
    result = run(params, scenarios.x0s, scenarios.warmup, scenarios.keys)
    y = np.asarray(result.y)
    loop_s = time.perf_counter() - start
    decisions = y.shape[0] * (n_steps - setup.config.features.horizon)
    evals = np.asarray(result.n_evals)[:, setup.config.features.horizon:]
    # Batched: the loop's time (compile included) over every scenario's decisions.
    return {"per_state": long_run_means(setup, y).tolist(),
            "evaluations_per_decision": float(evals.mean()),
            "ms_per_decision_batched": loop_s / decisions * 1e3, "loop_s": loop_s}


def summary(per_state, collapse_threshold: float) -> dict:
    """The mean, the worst state and the collapsed states (below the study's threshold)."""
    per_state = np.asarray(per_state)
    return {"mean": float(per_state.mean()), "worst": float(per_state.min()),
            "collapsed": int(np.sum(per_state < collapse_threshold))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seeds", type=int, nargs="+", default=[9, 10])
    parser.add_argument("--methods", nargs="+", default=["deepc", "learned_dynamics"])
    parser.add_argument("--ours", type=Path,
                        default=ROOT / "docs/results/beyond_steady_fast_seed_study.json")
    parser.add_argument("--lambda-g", type=float, nargs="+", default=[0.1, 1.0, 10.0])
    parser.add_argument("--lambda-y", type=float, nargs="+", default=[1e2, 1e4])
    parser.add_argument("--deepc-columns", type=int, default=1000)
    parser.add_argument("--mppi-budgets", type=int, nargs="+", default=[1],
                        help="MPPI evaluations per decision as multiples of ours")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/peers/cstr.json")
    args = parser.parse_args(argv)
    use_cpu_cores()
    jax.config.update("jax_enable_x64", True)
    ours = json.loads(args.ours.read_text())
    budget = budget_of(ours)
    our_search = load_config(args.config).controller.search
    our_evals = our_search.n_starts * (our_search.gradient_steps + 1)
    # Four members of 32 x 32: a decision rolls the model out over the horizon for every
    # evaluation, 100 model steps where ours evaluates its cost once.
    narx = NarxSettings(mlp=dataclasses.replace(NarxSettings().mlp, widths=(32, 32)))
    out = {"date": time.strftime("%Y-%m-%d"), "machine": f"{platform.machine()}, "
           f"{len(jax.devices())} CPU devices",
           "commit": subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True,
                                    text=True, cwd=ROOT).stdout.strip(),
           "command": "python -m benchmarks.peers.side_by_side "
                      + " ".join(sys.argv[1:] if argv is None else argv),
           "config": args.config, "plant_samples": budget, "seeds": args.seeds,
           "ours_artifact": str(args.ours.relative_to(ROOT)),
           "our_evaluations_per_decision": our_evals,
           "narx": {"y_lags": narx.y_lags, "u_lags": narx.u_lags,
                    "widths": list(narx.mlp.widths), "n_members": narx.mlp.n_members}, "validation_seed": VALIDATION_SEED,
           "validation": {}, "methods": {}}
    if args.out.exists():  # a later run keeps the runs already measured on the same work
        earlier = json.loads(args.out.read_text())
        if earlier.get("plant_samples") == budget and earlier.get("narx") == out["narx"]:
            out["methods"] = earlier["methods"]
            out["validation"] = earlier.get("validation", {})
            out["commands"] = earlier.get("commands", []) + [earlier["command"]]
            out["seeds"] = sorted(set(earlier["seeds"]) | set(args.seeds))

    def done(method: str, seed: int) -> bool:
        return str(seed) in out["methods"].get(method, {})
    # A collapse is what the study calls one (its collapse_fraction of its reference).
    collapse = ours["collapse_threshold"]
    # Ours and the perfect-model ceiling are read from their artifact when the tables are
    # rendered (benchmarks/report.py), so it can be re-measured on its own.
    # Tuning on the validation run (another data seed, other states).
    validation = peer_setup(args.config, VALIDATION_SEED, budget, validation=True)
    out["decisions_per_scenario"] = n_steps_of(validation) - validation.config.features.horizon
    if "deepc" in args.methods and "deepc" not in out["validation"]:
        record = collect_data(validation, progress=False)
        grid = {}
        for lambda_g in args.lambda_g:
            for lambda_y in args.lambda_y:
                settings = DeePCSettings(n_columns=args.deepc_columns, lambda_g=lambda_g,
                                         lambda_y=lambda_y, condensed=True)
                grid[f"{lambda_g:g},{lambda_y:g}"] = run_deepc(validation, record, settings)
                print("deepc validation", lambda_g, lambda_y,
                      np.mean(grid[f"{lambda_g:g},{lambda_y:g}"]["per_state"]), flush=True)
        best = max(grid, key=lambda k: np.mean(grid[k]["per_state"]))
        out["validation"]["deepc"] = {"grid": {k: float(np.mean(v["per_state"]))
                                               for k, v in grid.items()}, "chosen": best}
    for seed in args.seeds:
        setup = peer_setup(args.config, seed, budget)
        record = collect_data(setup, progress=False)
        if "deepc" in args.methods and not done("deepc", seed):
            lambda_g, lambda_y = map(float, out["validation"]["deepc"]["chosen"].split(","))
            result = run_deepc(setup, record, DeePCSettings(
                n_columns=args.deepc_columns, lambda_g=lambda_g, lambda_y=lambda_y,
                condensed=True))
            out["methods"].setdefault("deepc", {})[str(seed)] = {
                **result, **summary(result["per_state"], collapse)}
            print("deepc", seed, out["methods"]["deepc"][str(seed)]["mean"], flush=True)
        budgets = [m for m in args.mppi_budgets if not done(f"learned_dynamics x{m}", seed)]
        if "learned_dynamics" in args.methods and budgets:
            start = time.perf_counter()
            params = fit_narx(record.y, record.u, narx)
            fit_s = time.perf_counter() - start
            for multiple in budgets:
                # Per start 1 + iterations x samples evaluations: ours' 41 (x1) is 5 x 8.
                per_start = multiple * our_evals // our_search.n_starts - 1
                n_samples = 8 * multiple
                search = Search("mppi", n_starts=our_search.n_starts,
                                n_iterations=max(1, per_start // n_samples), n_samples=n_samples)
                result = run_learned_dynamics(setup, params, narx, search)
                name = f"learned_dynamics x{multiple}"
                out["methods"].setdefault(name, {})[str(seed)] = {
                    **result, "fit_s": fit_s, **summary(result["per_state"], collapse)}
                print(name, seed, out["methods"][name][str(seed)]["mean"], flush=True)
        write_text_atomic(args.out, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
