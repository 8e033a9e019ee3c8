"""The forest walk before and after carrying each tree's node record, alternated in one run.

    python -m benchmarks.walk [--out benchmarks/walk.json] [--quick]

Setting A (``configs/paper_dof2.toml``: the 100-tree forest, knots {0, 10}, 1 x 30 Torczon).
Both walks are the exact lock-step walk of the deepest tree's depth:

* ``node-indexed`` (until 2026-12-15): each level gathers the record of the node a tree
  stands on, then that node's feature of the row;
* ``record-carried`` (:func:`jaxmpc.surrogates.forest.forest_predict`): the record of the
  node a tree stands on is carried, so each level gathers the row's feature and the
  children's records.

Timed, the two alternated in ``--rounds`` rounds: one decision of one state (on windows of
the learning record; the process is pinned to one core as ``benchmarks.latency``'s pinned
mode, so XLA runs it on one thread), the walk of a batch of decision rows (the regressors of
those windows' past with random knot values), and the batched closed loop of
``--states`` states x 500 samples on one device. Reported: medians and ranges, ns per node
visit (trees x levels walked per row), a row's own mean path, and whether the two walks gave
the same leaves (decisions and closed loops compared bit for bit).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def node_indexed_predict(params, features):
    """The walk as it was until 2026-12-15 (the reference the new one is timed against)."""
    import jax
    import jax.numpy as jnp

    from jaxmpc.surrogates.forest import FEATURE_BITS, MAX_FEATURES

    cluster = (jnp.int32(0) if params.centers.shape[0] == 1 else
               jnp.argmin(jnp.sum((features[None, :] - params.centers) ** 2, axis=1)))
    x32 = features.astype(jnp.float32)
    in_bounds = "promise_in_bounds"

    def descend(_, node):
        record = params.nodes.at[cluster, node].get(mode=in_bounds)
        threshold = jax.lax.bitcast_convert_type(record[:, 0], jnp.float32)
        feature, left = record[:, 1] & (MAX_FEATURES - 1), record[:, 1] >> FEATURE_BITS
        return left + (x32.at[feature].get(mode=in_bounds) > threshold).astype(jnp.int32)

    leaves = jax.lax.fori_loop(0, params.depth, descend, params.roots[cluster])
    per_tree = params.value.at[cluster, leaves].get(mode=in_bounds)
    mean = jnp.mean(per_tree)
    return mean + params.spread_weight * jnp.sqrt(jnp.mean((per_tree - mean) ** 2))


def restriction_bounds(params, n_fixed: int) -> dict:
    """What restricting every tree to the part reachable under fixed first ``n_fixed``
    features (a decision's past) could give, bounded over every value of them (cluster 0):
    the share of splits on fixed features, the most splits on free features on any path
    (the levels a restricted walk would need), the most leaves and nodes a restriction can
    keep per tree, and the widest level of a restricted tree (per original level)."""
    import numpy as np

    from jaxmpc.surrogates.forest import FEATURE_BITS, MAX_FEATURES

    nodes = np.asarray(params.nodes[0])
    leaf = ~np.isfinite(nodes[:, 0].view(np.float32))
    feature, left = nodes[:, 1] & (MAX_FEATURES - 1), nodes[:, 1] >> FEATURE_BITS
    fixed = ~leaf & (feature < n_fixed)
    depth = int(params.depth)
    free_levels = np.zeros(len(nodes), int)
    leaves, kept = np.ones(len(nodes), int), np.ones(len(nodes), int)
    width = np.zeros((len(nodes), depth + 1), int)
    width[:, 0] = 1
    # Children follow their parents in the level-major table: one pass from the end. A fixed
    # split keeps one child (either, whichever the fixed values pick), a free one both.
    for n in range(len(nodes) - 1, -1, -1):
        if leaf[n]:
            continue
        a, b = left[n], left[n] + 1
        if fixed[n]:
            free_levels[n] = max(free_levels[a], free_levels[b])
            leaves[n], kept[n] = max(leaves[a], leaves[b]), 1 + max(kept[a], kept[b])
            width[n, 1:] = np.maximum(width[a, :-1], width[b, :-1])
        else:
            free_levels[n] = 1 + max(free_levels[a], free_levels[b])
            leaves[n], kept[n] = leaves[a] + leaves[b], 1 + kept[a] + kept[b]
            width[n, 1:] = width[a, :-1] + width[b, :-1]
    roots = np.asarray(params.roots[0])
    return {"fixed_features": n_fixed,
            "share_of_splits_on_fixed": float(fixed.sum() / (~leaf).sum()),
            "most_free_levels": int(free_levels[roots].max()),
            "most_leaves_kept_per_tree": int(leaves[roots].max()),
            "most_nodes_kept_per_tree": int(kept[roots].max()),
            "nodes_per_tree": float(len(nodes) / len(roots)),
            "widest_level_kept": int(width[roots].max())}


def _spread(times) -> dict:
    import numpy as np

    t = np.asarray(times)
    return {"median": float(np.median(t)), "min": float(t.min()), "max": float(t.max()),
            "n": int(t.size)}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "walk.json")
    parser.add_argument("--quick", action="store_true", help="a small forest: a smoke test")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--states", type=int, default=100)
    args = parser.parse_args(argv)
    core = sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {core})  # before JAX starts: one thread, as the pinned decision

    import jax
    import jax.numpy as jnp
    import numpy as np

    from benchmarks.suite import (fitted_setting_a, forest_walk_statistics,
                                  machine_description, median_time)
    from jaxmpc.config import ClosedLoopConfig
    from jaxmpc.experiment import enable_x64, make_experiment_controller, run_closed_loop
    from jaxmpc.persistence import write_text_atomic
    from jaxmpc.surrogates.forest import forest_predict

    enable_x64()
    load_start = os.getloadavg()
    # One generator draws the windows and then the rows' knot values.
    rng = np.random.default_rng(0)
    setup, _, fitted, windows = fitted_setting_a(
        args.quick, {"plant.options.integrator": "auto"}, n_windows=30 if args.quick else 300,
        rng=rng)
    config, params = setup.config, fitted.params
    base = make_experiment_controller(setup, fitted)
    windows = [(jnp.asarray(y), jnp.asarray(u)) for y, u in windows]
    features = config.features
    knots_lo, knots_hi = np.tile(base.u_lo, base.n_knots), np.tile(base.u_hi, base.n_knots)
    rows = jnp.stack([base.regressor_of(jnp.asarray(rng.uniform(knots_lo, knots_hi)),
                                        jnp.concatenate([features(y), features(u)]))
                      for y, u in windows])
    states = 10 if args.quick else args.states
    scenarios = ClosedLoopConfig(t_final=config.closed_loop.t_final, seed=1,
                                 n_random_states=states, state_seed=11, chunk_size=100)

    walks = {"node-indexed": node_indexed_predict, "record-carried": forest_predict}
    times = {name: {"decision_s": [], "batch_s": [], "closed_loop_s": []} for name in walks}
    outputs = {}
    for _ in range(args.rounds):
        for name, predict in walks.items():
            controller = dataclasses.replace(base, predict=predict)
            decide = jax.jit(controller.decide)
            guess, key = controller.initial_guess(), jax.random.PRNGKey(0)
            for y, u in windows[:5]:  # compile and warm up
                jax.block_until_ready(decide(params, y, u, guess, key))
            decisions = []
            for y, u in windows:
                start = time.perf_counter()
                decision = jax.block_until_ready(decide(params, y, u, guess, key))
                times[name]["decision_s"].append(time.perf_counter() - start)
                decisions.append(np.asarray(decision.u))
            batched = jax.jit(jax.vmap(lambda f, p=predict: p(params, f)))
            times[name]["batch_s"].append(median_time(lambda: batched(rows), 5))
            result, _, run_s = run_closed_loop(setup, controller, params,
                                               scenario_config=scenarios)
            times[name]["closed_loop_s"].append(run_s)
            outputs.setdefault(name, (np.asarray(decisions), np.asarray(batched(rows)),
                                      np.asarray(result.y), int(decision.n_evals)))
    n_trees, depth = int(params.roots.shape[1]), int(params.depth)
    walk = forest_walk_statistics(fitted.reference.forests[0], np.asarray(rows), depth, 0.0)
    reference = outputs["node-indexed"]
    results = []
    for name in walks:
        t = times[name]
        per_row_s = np.asarray(t["batch_s"]) / rows.shape[0]
        results.append({
            "walk": name,
            "decision_ms": _spread(1e3 * np.asarray(t["decision_s"])),
            "batch_per_row_us": _spread(1e6 * per_row_s),
            "ns_per_node_visit": float(1e9 * np.median(per_row_s) / (n_trees * depth)),
            "levels_walked_per_row": depth,
            "closed_loop_s": _spread(t["closed_loop_s"]),
            "same_as_node_indexed": bool(all(np.array_equal(a, b) for a, b in
                                             zip(outputs[name][:3], reference[:3])))})
    out = {
        "command": "python -m benchmarks.walk" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d"), "machine": machine_description(),
        "pinned_core": core, "rounds": args.rounds,
        "setting": f"A ({config.name}: {n_trees}-tree forest, depth {depth}, knots {{0, 10}}, "
                   f"1 x 30 Torczon, {reference[3]} evaluations per decision)",
        "decisions": len(windows), "batch_rows": int(rows.shape[0]),
        "closed_loop_states": states, "mean_path_levels": walk["mean_path_levels"],
        # The past features come first in the regressor; the profile's follow.
        "restriction": restriction_bounds(
            params, base.n_features - base.knot_features.shape[1] * base.n_u),
        "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
        "rows": results,
    }
    write_text_atomic(args.out, json.dumps(out, indent=1))
    for row in results:
        print(f"{row['walk']}: decision {row['decision_ms']['median']:.3f} ms, "
              f"{row['ns_per_node_visit']:.2f} ns per node visit, closed loop "
              f"{row['closed_loop_s']['median']:.2f} s, same {row['same_as_node_indexed']}")
    return out


if __name__ == "__main__":
    main()
