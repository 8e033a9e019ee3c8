"""Time per decision of ours and the peers, side by side in one alternated run.

    python -m benchmarks.peers.timing --config beyond_steady [--seed 9] [--states 8]
        [--rounds 3] [--out benchmarks/peers/timing_cstr.json]

One data seed and the config's excitation (no iterative rounds: they change the fit's
weights, not the work of a decision; nor does the record's length change a DeePC decision, of
``n_columns`` columns, or a NARX rollout): ours (the config's surrogate and search, the
library's ``train`` and ``evaluate``), DeePC (the regularisation the side by side chose at
``--budget``, read from ``--side-by-side``) and the learned-dynamics controller at ours'
number of evaluations. Each round runs every method's closed loop from the same ``--states`` scenarios,
in turn, after one untimed run that compiles; the figure is the loop's wall time over its
decisions (plant steps included, compilation not), so the three count the same work. The
rounds' median and range are recorded, and DeePC's median QP solve on its own.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np

from jaxmpc.deepc import DeePC, DeePCSettings, deepc_closed_loop
from jaxmpc.learned_dynamics import fit_narx_record, make_learned_dynamics_controller
from jaxmpc.planner import make_planner
from benchmarks.peers.common import (
    NARX,
    ROOT,
    checkout_commit,
    chosen_lambdas,
    evaluations_per_decision,
    mppi_search,
    n_steps_of,
)
from jaxmpc.closed_loop import batched_closed_loop, use_cpu_cores
from jaxmpc.config import load_config
from jaxmpc.persistence import write_text_atomic
from jaxmpc.pipeline import build_scenarios, evaluate, prepare, train
from jaxmpc.study import seeded_config


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seed", type=int, default=9)
    parser.add_argument("--states", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--side-by-side", type=Path, default=ROOT / "benchmarks/peers/cstr.json")
    parser.add_argument("--budget", default=None,
                        help="the side by side's budget whose DeePC regularisation is timed "
                             "(default: its largest)")
    parser.add_argument("--deepc-lambdas", type=float, nargs=2, metavar=("G", "Y"),
                        help="DeePC's lambda_g and lambda_y (default: those the side by side "
                             "chose at --budget)")
    parser.add_argument("--deepc-linearisations", type=int, default=1)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/peers/timing_cstr.json")
    args = parser.parse_args(argv)
    if args.deepc_lambdas is None and not args.side_by_side.exists():
        parser.error(f"--side-by-side: no side-by-side artifact at {args.side_by_side}")
    if args.states < 1 or args.rounds < 1:
        parser.error(f"--states and --rounds must be >= 1; got {args.states}, {args.rounds}")
    use_cpu_cores()
    jax.config.update("jax_enable_x64", True)
    config = seeded_config(load_config(args.config).with_values({"iterate.rounds": 0}),
                           args.seed)
    if args.deepc_lambdas is not None:
        (lambda_g, lambda_y), budget = args.deepc_lambdas, None
    else:
        side = json.loads(args.side_by_side.read_text())
        budgets = side.get("budgets", {})
        budget = args.budget or max(budgets, key=int, default=None)
        if budget not in budgets:
            parser.error(f"--side-by-side: {args.side_by_side} has no budget {budget} (it "
                         f"has {sorted(budgets)})")
        lambda_g, lambda_y = chosen_lambdas(budgets[budget])
    setup = prepare(config)
    trained = train(setup)
    scenarios = build_scenarios(setup)
    scenarios = scenarios._replace(**{k: getattr(scenarios, k)[:args.states]
                                      for k in ("x0s", "warmup", "keys")})
    n_steps = n_steps_of(setup)
    decisions = args.states * (n_steps - config.features.horizon)
    record = trained.data  # the excitation record: y (T, n_y), u (T, n_u)
    deepc = DeePC(DeePCSettings(n_columns=1000, lambda_g=lambda_g, lambda_y=lambda_y,
                                n_linearisations=args.deepc_linearisations, condensed=True),
                  record.y, record.u, config.controller.profile, setup.cost, setup.plant.u_lo,
                  setup.plant.u_hi)
    our_evals = evaluations_per_decision(config.controller.search,
                                         config.controller.profile.n_knots * setup.plant.n_u)
    narx_search = mppi_search(config.controller.search, our_evals, 1)
    narx_params = fit_narx_record(record.y, record.u, NARX)
    narx = make_learned_dynamics_controller(
        NARX, make_planner(config.controller.profile, narx_search, setup.plant.u_lo,
                           setup.plant.u_hi), setup.cost, setup.plant.n_y)
    narx_loop = batched_closed_loop(setup.plant, narx, n_steps)

    def ours():
        return evaluate(trained, scenarios).run_s

    def run_deepc():
        start = time.perf_counter()
        run = deepc_closed_loop(setup.plant, deepc, scenarios.x0s, scenarios.warmup, n_steps)
        solves.append(float(np.median(run["decision_s"])))
        return time.perf_counter() - start

    def learned_dynamics():
        start = time.perf_counter()
        jax.block_until_ready(narx_loop(narx_params, scenarios.x0s, scenarios.warmup,
                                        scenarios.keys).y)
        return time.perf_counter() - start

    methods = {"ours": ours, "deepc": run_deepc, "learned_dynamics x1": learned_dynamics}
    solves: list[float] = []
    for run in methods.values():  # compile (and warm the solver) untimed
        run()
    solves.clear()
    seconds = {name: [] for name in methods}
    for _ in range(args.rounds):
        for name, run in methods.items():
            seconds[name].append(run())
            print(name, seconds[name][-1], flush=True)
    rows = {name: {"ms_per_decision": [s / decisions * 1e3 for s in values],
                   "median_ms": float(np.median(values) / decisions * 1e3),
                   "min_ms": float(np.min(values) / decisions * 1e3),
                   "max_ms": float(np.max(values) / decisions * 1e3)}
            for name, values in seconds.items()}
    rows["deepc"]["qp_solve_median_ms"] = float(np.median(solves) * 1e3)
    out = {"date": time.strftime("%Y-%m-%d"), "commit": checkout_commit(),
           "machine": f"{platform.machine()}, {len(jax.devices())} CPU devices",
           "command": "python -m benchmarks.peers.timing "
                      + shlex.join(sys.argv[1:] if argv is None else argv),
           "config": args.config, "data_seed": args.seed,
           "excitation_samples": config.excitation.n_samples, "deepc_from_budget": None if budget is None else int(budget),
           "states": args.states, "decisions_per_round": decisions, "rounds": args.rounds,
           "deepc": {"lambda_g": lambda_g, "lambda_y": lambda_y},
           "evaluations_per_decision": {
               "ours": our_evals, "deepc": "one QP",
               "learned_dynamics x1": evaluations_per_decision(
                   narx_search, config.controller.profile.n_knots * setup.plant.n_u)},
           "methods": rows}
    write_text_atomic(args.out, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
