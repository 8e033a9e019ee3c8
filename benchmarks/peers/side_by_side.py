"""Cost identification beside the peers a user would pick instead, on the same work.

    python -m benchmarks.peers.side_by_side --config beyond_steady
        --ours docs/results/beyond_steady_fast_seed_study.json [--variant "fast seed"]
        [--seeds 9 10 11 12 13] [--methods deepc learned_dynamics] [--mppi-budgets 1 4]
        [--out benchmarks/peers/cstr.json]

One run measures the peers at one data budget: the plant samples our setting used per seed
in the study artifact ``--ours`` (its ``--variant``, the first by default), excitation and
iterative rounds together. Every method gets that many plant samples per data seed (the
config's excitation family and seed; the peers take them all as excitation, since they have
no rounds), the same horizon, input box and input parameterisation, and is judged on the
same scenarios: the study's initial states, warm-up inputs, time span and headline window
(:func:`jaxmpc.study.seeded_config`), scored by the study's metric (``mean_y`` or ``value``).
Our setting's figures come from the study artifact itself when the tables are rendered
(``benchmarks/report.py``). Each peer's hyperparameters are chosen on a validation run (another
data seed and states drawn with another seed, never the evaluated ones) from a grid recorded
in the artifact, at each budget.

The artifact holds one plant, keyed by budget (``budgets["<samples>"]``); a later run adds
budgets, seeds, methods and grid points and keeps what was measured on the same work.
Timing is not measured here: ``benchmarks/peers/timing.py`` times every method's decisions
side by side in one alternated run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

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
from jaxmpc.diagnostics import window_key, window_means
from jaxmpc.optimisers import Search
from jaxmpc.persistence import write_text_atomic
from jaxmpc.pipeline import build_scenarios, collect_data, prepare, window_values
from jaxmpc.study import seeded_config

ROOT = Path(__file__).resolve().parents[2]
FORMAT = 2

#: The validation run that tunes each peer: a data seed and initial states nobody evaluates.
VALIDATION_SEED = 1000
VALIDATION_STATE_SEED = 77
VALIDATION_STATES = 4

#: The learned-dynamics model: four members of 32 x 32. A decision rolls the model out over
#: the horizon for every evaluation (100 model steps on the CSTR, where ours evaluates its
#: cost once), which the library default of 64 x 64 makes four times dearer.
NARX = NarxSettings(mlp=dataclasses.replace(NarxSettings().mlp, widths=(32, 32)))


def our_variant(ours: dict, variant: str | None) -> tuple[str, dict]:
    """The study artifact's ``variant`` (the first when ``None``): its name and summary."""
    name = variant or next(iter(ours["variants"]))
    if name not in ours["variants"]:
        raise ValueError(f"variant {name!r} is not in the study artifact (it has "
                         f"{sorted(ours['variants'])})")
    return name, ours["variants"][name]


def peer_setup(config, data_seed: int, n_samples: int, validation: bool = False):
    """The study's run of ``config`` on ``data_seed`` with ``n_samples`` of excitation and no
    iterative rounds (and, for validation, other initial states)."""
    changes = {"excitation.n_samples": n_samples, "iterate.rounds": 0}
    if validation:
        changes |= {"study.spec_states": False, "study.n_random_states": VALIDATION_STATES,
                    "study.state_seed": VALIDATION_STATE_SEED}
    return prepare(seeded_config(config.with_values(changes), data_seed))


def n_steps_of(setup) -> int:
    """The closed loop's samples in all, its warm-up included."""
    return int(round(setup.config.closed_loop.t_final / setup.plant.tau))


def headline_scores(setup, y, u, metric: str) -> np.ndarray:
    """Each scenario's study ``metric`` over the headline (last) window, ``(B,)`` from ``y:
    (B, T, n_y)``, ``u: (B, T, n_u)``: the mean of output 0 (``mean_y``) or the economic value
    ``-cost`` of the window's record (``value``), as the study scores its runs. The metric is
    the study's (``config.study.metric``): a seeded run's config has no ``[study]``."""
    window = setup.config.closed_loop.windows[-1]
    if metric == "mean_y":
        rows = window_means(y, setup.plant.tau, [window])
    else:
        rows = window_values(SimpleNamespace(y=np.asarray(y), u=np.asarray(u)), setup,
                             [window])
    return np.asarray([row[window_key(metric, window)] for row in rows])


def evaluations_per_decision(search: Search, n_params: int) -> int:
    """The cost evaluations ``search`` spends on one decision over ``n_params`` plan values,
    as the search itself counts them (``SearchResult.n_evals``, value and gradient counted as
    one), run once on a quadratic in the unit box."""
    lo, hi = jnp.zeros(n_params), jnp.ones(n_params)
    result = search(lambda x, _: jnp.sum((x - 0.3) ** 2), jax.random.key(0),
                    jnp.full(n_params, 0.5), None, lo, hi)
    return int(result.n_evals)


def mppi_search(our_search: Search, our_evals: int, multiple: int) -> Search:
    """MPPI with ``multiple`` times ``our_evals`` evaluations a decision over ours' number of
    starts: per start ``1 + iterations x samples``, samples ``8 x multiple``."""
    n_starts = our_search.n_starts
    per_start = multiple * our_evals // n_starts - 1
    n_samples = 8 * multiple
    return Search("mppi", n_starts=n_starts, n_iterations=max(1, per_start // n_samples),
                  n_samples=n_samples)


def run_deepc(setup, record, settings: DeePCSettings, metric: str) -> dict:
    """DeePC on ``record`` in closed loop from the setup's scenarios, scored by ``metric``."""
    scenarios = build_scenarios(setup)
    deepc = DeePC(settings, record.y, record.u, setup.config.controller.profile, setup.cost,
                  setup.plant.u_lo, setup.plant.u_hi)
    start = time.perf_counter()
    run = deepc_closed_loop(setup.plant, deepc, scenarios.x0s, scenarios.warmup,
                            n_steps_of(setup))
    return {"per_state": headline_scores(setup, run["y"], run["u"], metric).tolist(),
            "failed_decisions": int(run["failed"].sum()),
            "metric": metric, "lambda_g": settings.lambda_g, "lambda_y": settings.lambda_y,
            "wall_s": time.perf_counter() - start}


def run_learned_dynamics(setup, params, narx: NarxSettings, search: Search,
                         metric: str) -> dict:
    """The learned-dynamics controller on ``params`` in the batched closed loop, scored by
    ``metric``."""
    controller = make_learned_dynamics_controller(
        narx, setup.config.controller.profile, search, setup.cost, setup.plant.u_lo,
        setup.plant.u_hi, setup.plant.n_y)
    scenarios = build_scenarios(setup)
    run = batched_closed_loop(setup.plant, controller, n_steps_of(setup))
    start = time.perf_counter()
    result = run(params, scenarios.x0s, scenarios.warmup, scenarios.keys)
    evals = np.asarray(result.n_evals)[:, setup.config.features.horizon:]
    return {"per_state": headline_scores(setup, result.y, result.u, metric).tolist(),
            "evaluations_per_decision": float(evals.mean()), "metric": metric,
            "wall_s": time.perf_counter() - start}


def summary(per_state, collapse_threshold: float) -> dict:
    """The mean, the worst state and the collapsed states (below the study's threshold)."""
    per_state = np.asarray(per_state)
    return {"mean": float(per_state.mean()), "worst": float(per_state.min()),
            "collapsed": int(np.sum(per_state < collapse_threshold))}


def grid_key(lambda_g: float, lambda_y: float) -> str:
    return f"{lambda_g:g},{lambda_y:g}"


def chosen_lambdas(entry: dict) -> tuple[float, float]:
    """DeePC's ``(lambda_g, lambda_y)`` chosen on a budget's validation grid (``entry``: one
    budget of the artifact): the inverse of :func:`grid_key`."""
    lambda_g, lambda_y = map(float, entry["validation"]["deepc"]["chosen"].split(","))
    return lambda_g, lambda_y


def _relative(path: Path) -> str:
    """``path`` from the checkout's root when it lies inside it (as committed artifacts name
    each other), else whole."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def checkout_commit() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=ROOT).stdout.strip()


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--ours", type=Path,
                        default=ROOT / "docs/results/beyond_steady_fast_seed_study.json")
    parser.add_argument("--variant", default=None,
                        help="the study artifact's variant whose budget is measured")
    parser.add_argument("--seeds", type=int, nargs="+", default=[9, 10])
    parser.add_argument("--methods", nargs="+", default=["deepc", "learned_dynamics"],
                        choices=["deepc", "learned_dynamics"])
    parser.add_argument("--lambda-g", type=float, nargs="+", default=[100.0, 1000.0])
    parser.add_argument("--lambda-y", type=float, nargs="+", default=[1e4])
    parser.add_argument("--deepc-columns", type=int, default=1000)
    parser.add_argument("--deepc-linearisations", type=int, default=1,
                        help="cost linearisations a decision (more for a cost nonlinear in "
                             "y, u: the chemostat's productivity D X)")
    parser.add_argument("--mppi-budgets", type=int, nargs="+", default=[1],
                        help="MPPI evaluations per decision as multiples of ours")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/peers/cstr.json")
    args = parser.parse_args(argv)
    if not args.ours.exists():
        parser.error(f"--ours: no study artifact at {args.ours}")
    if any(m < 1 for m in args.mppi_budgets):
        parser.error(f"--mppi-budgets must be >= 1; got {args.mppi_budgets}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    use_cpu_cores()
    jax.config.update("jax_enable_x64", True)
    config = load_config(args.config)
    ours = json.loads(args.ours.read_text())
    variant_name, variant = our_variant(ours, args.variant)
    budget = int(variant["max_plant_samples"])
    our_search = config.controller.search
    metric = config.study.metric
    if metric != ours["study"]["metric"]:
        raise ValueError(f"--config scores by {metric!r}, the study artifact --ours by "
                         f"{ours['study']['metric']!r}: they are not the same study")
    command = "python -m benchmarks.peers.side_by_side " + shlex.join(
        sys.argv[1:] if argv is None else argv)
    narx_record = {"y_lags": NARX.y_lags, "u_lags": NARX.u_lags,
                   "widths": list(NARX.mlp.widths), "n_members": NARX.mlp.n_members}
    out = {"format": FORMAT, "config": args.config, "metric": metric,
           "narx": narx_record, "validation_seed": VALIDATION_SEED,
           "validation_states": {"n": VALIDATION_STATES, "state_seed": VALIDATION_STATE_SEED},
           "budgets": {}, "commands": []}
    if args.out.exists():  # a later run keeps what was measured on the same work
        earlier = json.loads(args.out.read_text())
        if earlier.get("format") != FORMAT or earlier.get("narx") != narx_record or (
                earlier.get("config") != args.config):
            raise ValueError(f"--out: {args.out} holds another side by side (format, config "
                             f"or NARX model differ); write to another file")
        out = earlier
    out |= {"date": time.strftime("%Y-%m-%d"), "commit": checkout_commit(),
            "machine": f"{platform.machine()}, {len(jax.devices())} CPU devices"}
    out["commands"].append(command)
    entry = out["budgets"].setdefault(str(budget), {"seeds": [], "validation": {},
                                                    "methods": {}})
    entry |= {"ours": {"artifact": _relative(args.ours), "variant": variant_name}}
    entry["seeds"] = sorted(set(entry["seeds"]) | set(args.seeds))
    # A collapse is what the study calls one (its collapse_fraction of its reference).
    collapse = ours["collapse_threshold"]

    def save():
        write_text_atomic(args.out, json.dumps(out, indent=1))

    validation = peer_setup(config, VALIDATION_SEED, budget, validation=True)
    out["decisions_per_scenario"] = n_steps_of(validation) - validation.config.features.horizon
    our_evals = evaluations_per_decision(
        our_search, config.controller.profile.n_knots * validation.plant.n_u)
    entry["our_evaluations_per_decision"] = our_evals

    def deepc_settings(lambda_g, lambda_y):
        return DeePCSettings(n_columns=args.deepc_columns, lambda_g=lambda_g,
                             lambda_y=lambda_y, n_linearisations=args.deepc_linearisations,
                             condensed=True)

    if "deepc" in args.methods:
        tuned = entry["validation"].setdefault("deepc", {"grid": {}})
        missing = [(g, y) for g in args.lambda_g for y in args.lambda_y
                   if grid_key(g, y) not in tuned["grid"]]
        if missing:
            record = collect_data(validation, progress=False)
            for lambda_g, lambda_y in missing:
                run = run_deepc(validation, record, deepc_settings(lambda_g, lambda_y),
                                metric)
                tuned["grid"][grid_key(lambda_g, lambda_y)] = float(np.mean(run["per_state"]))
                print("deepc validation", lambda_g, lambda_y,
                      tuned["grid"][grid_key(lambda_g, lambda_y)], flush=True)
        tuned["chosen"] = max(tuned["grid"], key=tuned["grid"].get)
        save()
    chosen = chosen_lambdas(entry) if "deepc" in args.methods else None

    def done(method: str, seed: int) -> bool:
        run = entry["methods"].get(method, {}).get(str(seed))
        if run is None or method != "deepc":
            return run is not None
        return (run["lambda_g"], run["lambda_y"]) == chosen  # tuned for this grid

    for seed in args.seeds:
        budgets = [m for m in args.mppi_budgets if not done(f"learned_dynamics x{m}", seed)]
        need_deepc = "deepc" in args.methods and not done("deepc", seed)
        need_narx = "learned_dynamics" in args.methods and budgets
        if not (need_deepc or need_narx):
            continue
        setup = peer_setup(config, seed, budget)
        record = collect_data(setup, progress=False)
        if need_deepc:
            result = run_deepc(setup, record, deepc_settings(*chosen), metric)
            entry["methods"].setdefault("deepc", {})[str(seed)] = {
                **result, **summary(result["per_state"], collapse)}
            print("deepc", budget, seed, entry["methods"]["deepc"][str(seed)]["mean"],
                  flush=True)
            save()
        if need_narx:
            start = time.perf_counter()
            params = fit_narx(record.y, record.u, NARX)
            fit_s = time.perf_counter() - start
            for multiple in budgets:
                result = run_learned_dynamics(setup, params, NARX,
                                              mppi_search(our_search, our_evals, multiple),
                                              metric)
                name = f"learned_dynamics x{multiple}"
                entry["methods"].setdefault(name, {})[str(seed)] = {
                    **result, "fit_s": fit_s, **summary(result["per_state"], collapse)}
                print(name, budget, seed, entry["methods"][name][str(seed)]["mean"],
                      flush=True)
            save()
    save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
