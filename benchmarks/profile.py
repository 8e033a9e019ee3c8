"""Where the batched closed loop spends its time: a breakdown by component, measured.

    python -m benchmarks.profile [--states 100] [--out benchmarks/profile.json] [--quick]
        [--variants kvaerno5,auto]

For each path (MLP: ``configs/mlp_dof2.toml``; forest: ``configs/paper_dof2.toml``; both
setting A, 500 samples, 400 decisions per state) and each variant of the plant's integrator
(``kvaerno5``: the configs until 2026-12-15; ``auto``: the accuracy check's choice, Tsit5 on
the CSTR), on one JAX device, the closed loop of
``--states`` random initial states runs once compiled, then every component runs alone at the
same batch shape, jit-compiled and ``vmap``-ed exactly as inside the loop, on the loop's own
recorded signals:

* ``plant``: the 500 plant steps of every state, on the applied inputs (a ``scan``);
* ``features``: the past features of the 400 decisions;
* ``surrogate evaluations``: the decisions' searches with the real surrogate, minus the same
  searches with a free surrogate (a linear function of the regressor: no evaluation cost,
  same simplex updates, loops and selects); every loop in a search has a fixed trip count, so
  its cost does not depend on the values;
* ``search bookkeeping``: the searches with the free surrogate, minus ``features``;
* ``diagnostics``: the realised horizon cost and the drift score of every decision, and the
  consistency guard's online score;
* ``host transfers``: placing the inputs and fetching the result as NumPy arrays;
* ``loop machinery``: what is left of the total (buffer shifts, the guard, the scan).

XLA's own count of the total's floating-point operations (``cost_analysis``) is reported
beside it. Wall times, the median of ``--repeats`` runs after one warm-up run each, with the
machine's load average at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.bench import machine_description, median_time
from jaxmpc.closed_loop import batched_closed_loop, realised_costs
from jaxmpc.config import load_config
from jaxmpc.pipeline import build_scenarios, enable_x64, prepare, train
from jaxmpc.controller import make_controller
from jaxmpc.guard import Guard, drift_score
from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
PATHS = {"mlp": "mlp_dof2", "forest": "paper_dof2"}

#: The variants a profile compares: dotted config overrides on the shipped config.
VARIANTS = {
    "kvaerno5": {"plant.options.integrator": "kvaerno5"},
    "auto": {"plant.options.integrator": "auto"},
}


def free_surrogate(n_features: int, dtype):
    """A linear cost of the regressor: differentiable, and as cheap as a cost can be."""
    weights = jnp.linspace(-1.0, 1.0, n_features, dtype=dtype)
    return lambda params, features: jnp.dot(features, weights)


def sized(config, quick: bool, n_states: int):
    # The plant spec's reference states (the first n_states of them, if fewer) plus random
    # ones from its box.
    reference = prepare(config).spec.initial_states
    overrides = {"closed_loop.initial_states": [list(x) for x in reference[:n_states]],
                 "closed_loop.n_random_states": max(n_states - len(reference), 0),
                 "closed_loop.state_seed": 7}
    if quick:
        overrides.update({"excitation.n_samples": 3000, "excitation.max_duration": 20,
                          "features.horizon": 20, "controller.profile.knots": [0, 2],
                          "closed_loop.t_final": 1.0})
        overrides.update(config.surrogate.registered_kind.smoke_overrides())
    return config.with_values(overrides)


def profile_path(name: str, config, variant: dict, repeats: int) -> dict:
    """The breakdown of one path and variant (see the module docstring)."""
    config = config.with_values(variant)
    trained = train(config)
    setup, fitted, controller = trained.setup, trained.fitted, trained.controller
    plant, horizon = setup.plant, config.features.horizon
    scenarios = build_scenarios(setup)
    n_steps = int(round(config.closed_loop.t_final / plant.tau))
    guard = Guard.disabled(controller.n_features, controller.n_u)
    run = batched_closed_loop(plant, controller, n_steps, cost=setup.cost)
    args = (fitted.params, scenarios.x0s, scenarios.warmup, scenarios.keys, guard)
    compiled = run.compile(*args)
    analysis = compiled.cost_analysis()  # of one wave
    flops = None if analysis is None else float(analysis.get("flops", float("nan")))
    total_s = median_time(lambda: compiled(*args), repeats)
    result = jax.block_until_ready(compiled(*args))
    # Host transfers: placing the inputs and fetching the result as NumPy arrays.
    start = time.perf_counter()
    for _ in range(repeats):
        placed = run.place(scenarios.x0s, scenarios.warmup, scenarios.keys)
        jax.block_until_ready([arrays for _, arrays in placed.waves])
        jax.tree_util.tree_map(np.asarray, result)
    host_s = (time.perf_counter() - start) / repeats

    y, u = jnp.asarray(result.y), jnp.asarray(result.u)
    n_decisions = n_steps - horizon
    # The observation of decision j at sample k = N + j: y[k-N+1..k], u[k-N..k-1].
    starts = jnp.arange(n_decisions)
    take = jax.vmap(lambda s, a, length: jax.lax.dynamic_slice_in_dim(a, s, length),
                    in_axes=(0, None, None))
    y_windows = jax.vmap(lambda a: take(starts + 1, a, horizon))(y)  # (B, D, N, n_y)
    u_windows = jax.vmap(lambda a: take(starts, a, horizon))(u)
    warm = jnp.broadcast_to(controller.initial_guess(), (n_decisions,)
                            + controller.initial_guess().shape).astype(y.dtype)
    decision_keys = jax.vmap(lambda k: jax.random.split(k, n_decisions))(scenarios.keys)

    def over_decisions(decide_one):
        def per_state(ys, us, keys):
            def body(_, inputs):
                return None, decide_one(*inputs)
            return jax.lax.scan(body, None, (ys, us, warm, keys))[1]
        return jax.jit(jax.vmap(per_state))

    def searches(ctl):
        return over_decisions(lambda yp, up, w, k: ctl.decide(
            fitted.params, yp, up, w, k).predicted_cost)

    features = controller.settings.features
    past_features = over_decisions(lambda yp, up, w, k: jnp.concatenate(
        [features(yp), features(up)]))
    free = make_controller(config.controller, free_surrogate(controller.n_features, y.dtype),
                           plant.u_lo, plant.u_hi, plant.n_y)
    plant_run = jax.jit(jax.vmap(lambda x0, us: jax.lax.scan(
        lambda x, u_k: (plant.step(x, u_k)[0], None), x0, us)[0]))

    def diagnostics(y, u, decided):
        def per_state(y_s, u_s, f_s):
            realised = realised_costs(setup.cost, y_s, u_s, horizon)
            drift = jax.vmap(lambda f: jnp.max(drift_score(guard, f)))(f_s)
            online = jax.vmap(lambda yw, uw: setup.cost(yw, uw))(
                take(starts + 1, y_s, horizon), take(starts, u_s, horizon))
            return realised, drift, online
        return jax.vmap(per_state)(y, u, decided)

    decided_features = jnp.zeros((y.shape[0], n_decisions, controller.n_features), y.dtype)
    real_searches, free_searches = searches(controller), searches(free)
    diagnose = jax.jit(diagnostics)
    windows = (y_windows, u_windows, decision_keys)
    timings = {
        "plant": median_time(lambda: plant_run(scenarios.x0s, u), repeats),
        "features": median_time(lambda: past_features(*windows), repeats),
        "searches": median_time(lambda: real_searches(*windows), repeats),
        "searches_free": median_time(lambda: free_searches(*windows), repeats),
        "diagnostics": median_time(lambda: diagnose(y, u, decided_features), repeats),
    }
    parts = {
        "surrogate evaluations": timings["searches"] - timings["searches_free"],
        "plant": timings["plant"],
        "search bookkeeping": timings["searches_free"] - timings["features"],
        "features": timings["features"],
        "diagnostics": timings["diagnostics"],
        "host transfers": host_s,
    }
    # What is left of the total (host transfers counted once, in their own part).
    parts["loop machinery"] = total_s - sum(v for k, v in parts.items() if k != "host transfers")
    n_states = int(scenarios.x0s.shape[0])
    evals = float(np.asarray(result.n_evals)[:, horizon:].mean())
    return {
        "path": name, "variant": variant, "config": config.name, "states": n_states,
        "samples": n_steps, "decisions_per_state": n_decisions,
        "evals_per_decision": evals, "total_s": total_s + host_s,
        "xla_flops": flops,
        "parts_s": parts,
        "parts_share": {k: v / (total_s + host_s) for k, v in parts.items()},
        "ns_per_evaluation": 1e9 * parts["surrogate evaluations"] / (
            n_states * n_decisions * evals),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--paths", default="mlp,forest")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "profile.json")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    args = parser.parse_args(argv)
    enable_x64()
    load_start = os.getloadavg()[0]
    rows = []
    for name in args.paths.split(","):
        config = sized(load_config(ROOT / "configs" / f"{PATHS[name]}.toml"), args.quick,
                       args.states)
        for variant in args.variants.split(","):
            row = profile_path(name, config, VARIANTS[variant], args.repeats)
            row["variant_name"] = variant
            print(f"{name} / {variant}: {row['total_s']:.2f} s; " + ", ".join(
                f"{k} {v:.2f}" for k, v in row["parts_s"].items()), flush=True)
            rows.append(row)
    out = {
        "command": "python -m benchmarks.profile " + " ".join(argv or []),
        "date": time.strftime("%Y-%m-%d"),
        "machine": machine_description(),
        "load_average": {"start": load_start, "end": os.getloadavg()[0]},
        "quick": args.quick,
        "rows": rows,
    }
    write_text_atomic(args.out, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
