"""What each grid of the fair rematch costs in closed-loop time on this machine, measured.

    python -m benchmarks.rematch_sizing [--plant cstr] [--seed 1000] [--samples 50]
        [--out benchmarks/rematch_sizing_<plant>.json]

For every method of the protocol (``studies/rematch_protocol.toml``) the first variant of its
validation grid on ``--plant`` is trained once on validation seed ``--seed`` (its model as
the grid builds it and fitted as the grid's first fit is, after a fit of one epoch that
compiles what a process keeps) and runs the library's closed loop
([`jaxmpc.pipeline.evaluate`][jaxmpc.pipeline.evaluate]) on the validation states for
``--samples`` and for twice as many decisions after the horizon's warm-up, each once to
compile and once timed: the difference is the marginal cost of ``--samples`` decisions,
without the warm-up's plant steps and a loop's fixed costs.

From the config it counts the decisions one validation run makes: every validation state
over the study's time, and the check runs of the first fit and of each round. Their product
with the measured seconds a decision is the run's closed-loop time, and times the grid's
variants and seeds its closed-loop time on this machine, all scenarios of a batch at once.
The check runs are batches of fewer scenarios, which costs more a scenario: the closed loop's
projection is a lower bound. A run's fits (the first and one a round) are projected at the
first fit's time each; a round's refit learns from more rows, so that is a lower bound too.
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
#: The epochs of each learned model, set to one in the fit that compiles.
EPOCHS = ("surrogate.mlp.max_epochs", "controller.learned_dynamics.mlp.max_epochs",
          "controller.learned_dynamics.rollout_epochs")


def grid_config(plant: str, method: str):
    """``(variant name, config, number of variants)`` of ``method``'s validation grid on
    ``plant``: its first file's first variant."""
    from jaxmpc.config import load_config

    files = sorted((ROOT / "studies" / "rematch").glob(
        f"rematch_{plant}_validation_{method}*.toml"))
    configs = [load_config(f) for f in files]
    name, overrides = next(iter(configs[0].study.variants.items()))
    return name, configs[0].with_values(overrides), sum(len(c.study.variants) for c in configs)


def decisions_of_a_run(config, tau: float) -> dict[str, int]:
    """The closed-loop decisions of one study run of ``config`` (already seeded): every
    scenario's steps after the horizon's warm-up, on the study's states and in the check runs
    of the first fit and of each round."""
    horizon = config.features.horizon
    closed = config.closed_loop
    n_states = len(closed.initial_states) + closed.n_random_states
    states = n_states * (round(closed.t_final / tau) - horizon)
    check = config.iterate.check
    checks = 0 if not config.iterate.rounds or check is None else (
        (1 + config.iterate.rounds) * check.n_runs * (round(check.t_final / tau) - horizon))
    return {"states": states, "checks": checks}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="cstr")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=50)
    parser.add_argument("--out", type=Path, default=None,
                        help="default: benchmarks/rematch_sizing_<plant>.json")
    args = parser.parse_args(argv)
    if args.plant not in PROTOCOL["plants"]:
        parser.error(f"--plant must be one of {sorted(PROTOCOL['plants'])}; got {args.plant!r}")
    if args.seed not in PROTOCOL["validation"]["data_seeds"]:
        parser.error(f"--seed must be a validation seed {PROTOCOL['validation']['data_seeds']}; "
                     f"got {args.seed}")
    if args.samples < 1:
        parser.error(f"--samples must be >= 1; got {args.samples}")
    out = args.out or ROOT / f"benchmarks/rematch_sizing_{args.plant}.json"

    import jax

    from jaxmpc.atomic import write_text_atomic
    from jaxmpc.closed_loop import use_cpu_cores
    from jaxmpc.pipeline import prepare, train
    from jaxmpc.study import seeded_config

    use_cpu_cores()
    n_seeds = len(PROTOCOL["validation"]["data_seeds"])
    rows = {}
    for method in PROTOCOL["methods"]["names"]:
        variant, config, n_variants = grid_config(args.plant, method)
        run = seeded_config(config, args.seed)
        setup = prepare(run)
        tau, horizon = setup.plant.tau, run.features.horizon
        decisions = decisions_of_a_run(run, tau)
        # A first fit of one epoch compiles the programs a process keeps (ours' epoch program
        # is one for every fit), as the grid's later fits find them; then the run's own first
        # fit, timed by its own clock (without the record's simulation).
        timed = run.with_values({"iterate.rounds": 0})
        one_epoch = {k: 1 for k in EPOCHS if _has(run, k.rsplit(".", 1)[0])}  # its tables'
        train(prepare(timed.with_values(one_epoch)))
        trained = train(prepare(timed))
        fit_s = trained.fitted.fit_s
        fits = 1 + run.iterate.rounds  # every round refits, with check runs or without
        # The marginal cost of a decision: a loop of 2K decisions less one of K, each timed
        # after it compiles, so the warm-up's plant steps and a loop's fixed costs cancel.
        seconds = {}
        for k in (args.samples, 2 * args.samples):
            seconds[k], n_scenarios = timed_loop(trained, timed, horizon, k, tau)
        run_s = seconds[2 * args.samples] - seconds[args.samples]
        timed_decisions = n_scenarios * args.samples
        per_decision = run_s / timed_decisions
        run_hours = (decisions["states"] + decisions["checks"]) * per_decision / 3600
        rows[method] = {
            "variant": variant, "grid_variants": n_variants, "grid_runs": n_variants * n_seeds,
            "timed_decisions": timed_decisions, "timed_s": run_s,
            "loop_s": {str(k): v for k, v in seconds.items()},
            "ms_per_decision": per_decision * 1e3, "first_fit_s": fit_s,
            "fits_per_run": fits, "fit_hours_per_run": fits * fit_s / 3600,
            "decisions_per_run": decisions,
            "closed_loop_hours_per_run": run_hours,
            "closed_loop_hours_per_grid": run_hours * n_variants * n_seeds}
        print(f"{method} ({variant}): {per_decision * 1e3:.2f} ms a decision, "
              f"{run_hours:.2f} h a run, {rows[method]['closed_loop_hours_per_grid']:.1f} h "
              f"the grid; its first fit {fit_s:.1f} s, {fits} fits a run", flush=True)
    record = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {len(jax.devices())} CPU devices",
        "command": "python -m benchmarks.rematch_sizing "
                   + shlex.join(sys.argv[1:] if argv is None else argv),
        "plant": args.plant, "data_seed": args.seed, "samples": args.samples,
        "figure": "closed-loop time at the throughput of the validation states in one batch "
                  "(a lower bound of a grid's closed loop), and a run's fits as its first "
                  "fit's time for each (refits learn from more rows)",
        "methods": rows}
    write_text_atomic(out, json.dumps(record, indent=1))
    print(f"wrote {out}")
    return 0


def timed_loop(trained, config, horizon: int, k: int, tau: float) -> tuple[float, int]:
    """``(seconds, scenarios)`` of ``trained``'s closed loop on ``config``'s validation
    states for ``horizon`` warm-up samples then ``k`` decisions, timed after a first call
    compiles it.

    Raises:
        RuntimeError: the loop did not make ``k`` decisions a scenario (a first version passed
            built scenarios, and the loop ran the study's whole time on both lengths).
    """
    from jaxmpc.pipeline import evaluate

    loop = config.with_values({"closed_loop.t_final": (horizon + k) * tau}).closed_loop
    evaluate(trained, loop)  # compiles
    evaluation = evaluate(trained, loop)
    n_scenarios, n_samples = evaluation.result.u.shape[:2]
    if n_samples - horizon != k:
        raise RuntimeError(f"the timed loop made {n_samples - horizon} decisions a scenario, "
                           f"not {k}")
    return evaluation.run_s, int(n_scenarios)


def _has(config, dotted: str) -> bool:
    """Whether ``config`` has the setting ``dotted`` (``section.sub.key``): a method's table
    exists only under its own method."""
    node = config.to_dict()
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


if __name__ == "__main__":
    raise SystemExit(main())
