"""Time per decision of every method's chosen setting in the fair rematch, in one alternated run.

    python -m benchmarks.rematch_timing --plant chemostat [--seed 1000] [--rounds 3]
        [--out benchmarks/rematch_timing_chemostat.json]

Each method of the protocol (``studies/rematch_protocol.toml``) whose evaluation file has been
written is timed at the setting validation chose, as that file runs it without rounds (its
``"..., without rounds"`` variant: the main budget of excitation alone; the rounds change the
fit's weights, not the work of a decision, and a DeePC keeps every column of the record
either way; tests/test_rematch_protocol.py checks that the file runs the winner). It is
trained once on data seed ``--seed`` (a validation seed: a timing chooses nothing). Every
method then runs the library's closed loop
([`jaxmpc.pipeline.evaluate`][jaxmpc.pipeline.evaluate]) from the same validation
scenarios, in turn, ``--rounds`` times after one untimed run that compiles.

The figure is **batched throughput**: the loop's wall time (plant steps included,
compilation not) over its decisions, all scenarios of one batch at once, so every method
counts the same work. It is not a single plant's latency (``benchmarks/latency.py``). The
rounds' median and range are recorded, with the mean evaluations of the learned model per
decision (``n_evals``; a DeePC decision solves one QP a cost linearisation).
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


PROTOCOL = tomllib.loads((ROOT / "studies" / "rematch_protocol.toml").read_text())


def chosen_configs(plant: str) -> dict:
    """``{method: (variant name, config)}``: the chosen setting of every method whose
    evaluation file on ``plant`` exists, as it runs without rounds."""
    from jaxmpc.config import load_config

    chosen = {}
    for method in PROTOCOL["methods"]["names"]:
        path = ROOT / "studies" / "rematch" / f"rematch_{plant}_evaluation_{method}.toml"
        if not path.exists():
            continue
        config = load_config(path)
        (without,) = [name for name in config.study.variants if name.endswith(", without rounds")]
        chosen[method] = (without.removesuffix(", without rounds"),
                          config.with_values(config.study.variants[without]))
    return chosen


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="chemostat")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None,
                        help="default: benchmarks/rematch_timing_<plant>.json")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1; got {args.rounds}")
    if args.plant not in PROTOCOL["plants"]:
        parser.error(f"--plant must be one of {sorted(PROTOCOL['plants'])}; got {args.plant!r}")
    if args.seed not in PROTOCOL["validation"]["data_seeds"]:
        parser.error(f"--seed must be a validation seed {PROTOCOL['validation']['data_seeds']}; "
                     f"got {args.seed}")
    out = args.out or ROOT / f"benchmarks/rematch_timing_{args.plant}.json"

    import jax
    import numpy as np

    from jaxmpc.atomic import write_text_atomic
    from jaxmpc.closed_loop import use_cpu_cores
    from jaxmpc.pipeline import build_scenarios, evaluate, prepare, train
    from jaxmpc.study import seeded_config

    use_cpu_cores()
    chosen = chosen_configs(args.plant)
    if not chosen:
        parser.error(f"no evaluation file of {args.plant} has been written yet")
    trained, fit_s = {}, {}
    for method, (variant, config) in chosen.items():
        start = time.perf_counter()
        trained[method] = train(prepare(seeded_config(config, args.seed)))
        fit_s[method] = time.perf_counter() - start
        print(f"{method} ({variant}): trained in {fit_s[method]:.0f} s", flush=True)
    # One set of scenarios for all: the validation states, as the studies draw them.
    first = next(iter(trained.values())).setup
    scenarios = build_scenarios(first)
    horizon = first.config.features.horizon

    evals = {}
    for method, model in trained.items():  # compile untimed
        result = evaluate(model, scenarios).result
        evals[method] = float(np.asarray(result.n_evals)[:, horizon:].mean())
    n_steps = np.asarray(result.u).shape[1]
    decisions = int(scenarios.x0s.shape[0] * (n_steps - horizon))
    seconds = {method: [] for method in trained}
    for _ in range(args.rounds):
        for method, model in trained.items():
            seconds[method].append(evaluate(model, scenarios).run_s)
            print(method, f"{seconds[method][-1]:.2f} s", flush=True)
    rows = {method: {"variant": chosen[method][0],
                     "ms_per_decision": [s / decisions * 1e3 for s in values],
                     "median_ms": float(np.median(values) / decisions * 1e3),
                     "min_ms": float(np.min(values) / decisions * 1e3),
                     "max_ms": float(np.max(values) / decisions * 1e3),
                     "evaluations_per_decision": evals[method],
                     "train_s": fit_s[method]}
            for method, values in seconds.items()}
    record = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {len(jax.devices())} CPU devices",
        "command": "python -m benchmarks.rematch_timing "
                   + shlex.join(sys.argv[1:] if argv is None else argv),
        "plant": args.plant, "data_seed": args.seed,
        "states": int(scenarios.x0s.shape[0]), "state_seed": PROTOCOL["validation"]["state_seed"],
        "decisions_per_round": decisions, "rounds": args.rounds,
        "figure": "batched throughput: the closed loop's wall time over its decisions, all "
                  "scenarios in one batch, compilation excluded",
        "methods": rows}
    write_text_atomic(out, json.dumps(record, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
