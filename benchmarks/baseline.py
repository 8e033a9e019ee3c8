"""The fair baseline: jaxmpc against the paper's stack on the same model, alternated.

Both stacks run the same work: the same fitted model (a scikit-learn forest of 100 trees,
and one of 20 trees; the MLP ensemble of ``mlp_dof2`` evaluated with NumPy), the same Torczon
budget of the paper's settings (A: knots {0,10}, 1 x 30; B: {0,5,10,20}, 3 x 50), and the
plain mean of the trees on both sides (``spread_weight = 0``: the paper's cost; the spread
costs the JAX walk nothing but would cost scikit-learn a per-tree loop). Every evaluation of
both stacks is counted.

For each row, rounds alternate: jaxmpc's batched closed loop (9 states x 500 samples, 400
decisions each, compiled once before the rounds), then the paper's stack (RK4, NumPy
features, one-row ``predict`` inside PyPI ``torczon``) on ``--states`` states x ``--steps``
decisions. Each round records wall and process CPU time; the table gives the median and the
range per decision and per evaluation, and the 9 x 400-decision time from the median. The
load average is recorded at the start and the end.

    python -m benchmarks.baseline [--rounds 3] [--states 2] [--steps 40 10] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from datetime import date
from pathlib import Path

import jax
import numpy as np

from benchmarks.paper_stack import paper_stack_run
from benchmarks.bench import machine_description
from jaxmpc.closed_loop import batched_closed_loop, run_in_chunks
from jaxmpc.config import ExperimentConfig, load_config
from jaxmpc.experiment import DATA_SECTIONS
from jaxmpc.pipeline import build_scenarios, enable_x64, train
from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = {"A": "paper_dof2", "B": "paper_dof4"}
QUICK = {"excitation.n_samples": 3000, "closed_loop.t_final": 2.4}


def row_jobs(quick: bool, sizes) -> list[tuple[str, str, int | None, ExperimentConfig, str]]:
    """``(setting, surrogate, trees, config, baseline label)`` per table row."""
    extra = QUICK if quick else {}
    jobs = []
    for trees in sizes:
        for setting, name in SETTINGS.items():
            config = load_config(ROOT / "configs" / f"{name}.toml").with_values(
                {**extra, "surrogate.forest.spread_weight": 0.0,
                 "surrogate.forest.n_estimators": trees})
            jobs.append((setting, f"forest, {trees} trees", trees, config,
                         f"paper's stack (scikit-learn predict, {trees} trees)"))
    mlp = load_config(ROOT / "configs" / "mlp_dof2.toml")
    mlp = mlp.with_values({**extra, **(mlp.surrogate.registered_kind.smoke_overrides() if quick
                                       else {})})
    jobs.append(("A", "MLP (mlp_dof2)", None, mlp, "NumPy MLP, one row, in PyPI torczon"))
    return jobs


def _summary(walls, cpus, evals, decisions_per_round) -> dict:
    wall = [w / decisions_per_round for w in walls]
    cpu = [c / decisions_per_round for c in cpus]
    return {"wall_s_per_decision": wall, "cpu_s_per_decision": cpu,
            "evals_per_decision": float(np.mean(evals)) / decisions_per_round,
            "wall_s_per_decision_median": float(np.median(wall)),
            "study_s_median": float(np.median(wall)) * 9 * 400}


def measure(job, data_cache: dict, rounds: int, states: int, steps: dict, log) -> dict:
    setting, label, trees, config, base_label = job
    data_key = json.dumps({s: config.to_dict().get(s) for s in DATA_SECTIONS}, sort_keys=True)
    trained = train(config, data=data_cache.get(data_key))
    data_cache[data_key] = trained.data
    setup, fitted = trained.setup, trained.fitted
    scenarios = build_scenarios(setup)
    n_steps = int(round(config.closed_loop.t_final / setup.plant.tau))
    horizon = config.features.horizon
    run = batched_closed_loop(setup.plant, trained.controller, n_steps, cost=setup.cost)
    compiled = run.compile(fitted.params, scenarios.x0s, scenarios.warmup, scenarios.keys, None)
    # The other stack's one-row evaluation of the same model (the kind's registry entry),
    # checked against the JAX surrogate on a few rows.
    evaluate = fitted.kind.host_predict(fitted.params, fitted.host_model)
    probe = np.asarray(trained.data.learning_set.features[:5])
    here = np.asarray(jax.vmap(lambda f: fitted.kind.predict(fitted.params, f))(probe))
    np.testing.assert_allclose([evaluate(r) for r in probe], here, rtol=1e-4, atol=1e-6)
    n_base = min(steps[setting], n_steps - horizon)
    jax_w, jax_c, jax_e, base_w, base_c, base_e = [], [], [], [], [], []
    for r in range(rounds):  # alternated: jaxmpc, baseline, jaxmpc, baseline, ...
        wall, cpu = time.perf_counter(), time.process_time()
        result = jax.block_until_ready(run_in_chunks(compiled, fitted.params, scenarios.x0s,
                                                     scenarios.warmup, scenarios.keys))
        jax_w.append(time.perf_counter() - wall)
        jax_c.append(time.process_time() - cpu)
        jax_e.append(float(np.asarray(result.n_evals)[:, horizon:].sum()))
        runs = [paper_stack_run(evaluate, config, np.asarray(scenarios.x0s[i]),
                                np.asarray(scenarios.warmup[i, :, 0]), n_base, seed=i)
                for i in range(states)]
        base_w.append(sum(x.wall_s for x in runs))
        base_c.append(sum(x.cpu_s for x in runs))
        base_e.append(float(sum(x.n_evals for x in runs)))
        log(f"{setting} {label} round {r + 1}: jaxmpc {jax_w[-1]:.2f} s, baseline "
            f"{base_w[-1]:.2f} s ({states} x {n_base} decisions)")
    n_jax = scenarios.x0s.shape[0] * (n_steps - horizon)
    jaxmpc = {"label": f"jaxmpc ({scenarios.x0s.shape[0]} states x {n_steps - horizon} "
                       f"decisions, batched)", **_summary(jax_w, jax_c, jax_e, n_jax)}
    baseline = {"label": f"{base_label} ({states} x {n_base} decisions)",
                **_summary(base_w, base_c, base_e, states * n_base)}
    return {"setting": setting, "surrogate": label, "trees": trees,
            "config": config.name, "jaxmpc": jaxmpc, "baseline": baseline,
            "speedup_wall": baseline["wall_s_per_decision_median"]
            / jaxmpc["wall_s_per_decision_median"]}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks"))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--states", type=int, default=2)
    parser.add_argument("--steps", type=int, nargs=2, default=(40, 10), metavar=("A", "B"))
    parser.add_argument("--sizes", type=int, nargs="+", default=(100, 20))
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    args = parser.parse_args(argv)
    enable_x64()
    load_start = os.getloadavg()
    steps = {"A": args.steps[0], "B": args.steps[1]}
    rows, data_cache = [], {}
    for job in row_jobs(args.quick, args.sizes):
        rows.append(measure(job, data_cache, args.rounds, args.states, steps, print))
    results = {"date": date.today().isoformat(), "machine": machine_description(),
               "quick": args.quick,
               "rounds": args.rounds, "load_start": list(load_start),
               "load_end": list(os.getloadavg()), "rows": rows}
    name = "baseline_quick.json" if args.quick else "baseline.json"
    write_text_atomic(Path(args.out) / name, json.dumps(results, indent=2))
    for row in rows:
        print(f"{row['setting']} {row['surrogate']}: baseline "
              f"{row['baseline']['wall_s_per_decision_median'] * 1e3:.1f} ms / decision, "
              f"jaxmpc {row['jaxmpc']['wall_s_per_decision_median'] * 1e3:.3f} ms: "
              f"{row['speedup_wall']:.0f}x")
    return results


if __name__ == "__main__":
    main()
