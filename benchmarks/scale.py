"""Thousands of closed loops: the same fitted controllers, before and after, in one run.

    python -m benchmarks.scale [--out benchmarks/scale.json] [--quick]

For each path (MLP: ``configs/mlp_dof2.toml``; forest: ``configs/paper_dof2.toml``) the
surrogate is fitted once and saved; every case then runs in a subprocess of its own (the JAX
CPU device count is fixed when a process's backend starts) on the same controller, 1,000 (or
10,000) random initial states x 500 samples, in chunks of 100 scenarios:

* ``before``: the plant as the configs shipped it until 2026-12-15 (Kvaerno5) on one JAX
  device, which XLA runs a small closed-loop step on with one thread, and on the forest
  path the forest walk as it was until 2026-12-15 (the node-indexed walk,
  :func:`benchmarks.walk.node_indexed_predict`);
* ``old walk`` (forest path only): as ``after`` but with the node-indexed walk, so that the
  walk's share of the speed-up is measured in the same run;
* ``after``: the plant's ``integrator = "auto"`` (the accuracy check picks Tsit5 on the
  CSTR), one JAX CPU device per core (:func:`jaxmpc.closed_loop.use_cpu_cores`, what
  ``jaxmpc run --cpu-devices 0`` does), the scenarios sharded over them, and the library's
  forest walk (:func:`jaxmpc.surrogates.forest.forest_predict`, which carries each tree's
  node record; the same leaves).

The controller, the states, the warm-ups and the search keys are the same in both; the
decisions differ through the plant solve (within the integrator check's ``1e-5``) and, on
the MLP path, the float32 rounding of the sharded evaluations, and the table reports how
far each scenario's mean ``y`` over the last 40 % of the run ([6, 10]) moved. Wall times of the
runs after compilation (compile times beside them), the machine's load average at the start
and the end of the whole run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PATHS = {"mlp": "mlp_dof2", "forest": "paper_dof2"}
CASES = {
    "before": {"plant.options.integrator": "kvaerno5", "devices": 1, "walk": "node-indexed"},
    "old walk": {"plant.options.integrator": "auto", "devices": None, "walk": "node-indexed"},
    "after": {"plant.options.integrator": "auto", "devices": None, "walk": "record-carried"},
}
#: The cases each path runs at its first size (the walk matters on the forest path only).
PATH_CASES = {"mlp": ("before", "after"), "forest": ("before", "old walk", "after")}


def child(args) -> dict:
    """One case in this process: pin the device count first, then run the closed loop."""
    from jaxmpc.closed_loop import use_cpu_cores

    devices = use_cpu_cores(args.devices)
    import numpy as np

    from jaxmpc.config import ClosedLoopConfig, load_config
    from jaxmpc.diagnostics import window_means
    from jaxmpc.experiment import prepare, run_closed_loop
    from jaxmpc.persistence import load_controller

    config = load_config(ROOT / "configs" / f"{args.config}.toml").with_values(
        json.loads(args.overrides))
    setup = prepare(config)
    controller, params = load_controller(args.controller)
    if args.walk == "node-indexed":
        import dataclasses

        from benchmarks.walk import node_indexed_predict

        controller = dataclasses.replace(controller, predict=node_indexed_predict)
    # The plant's reference states and random ones from its box, ``--states`` in all.
    t_final = config.closed_loop.t_final
    reference = setup.spec.initial_states[:args.states]
    scenarios = ClosedLoopConfig(t_final=t_final, seed=1,
                                 initial_states=tuple(map(tuple, reference)),
                                 n_random_states=args.states - len(reference), state_seed=11,
                                 chunk_size=args.chunk)
    result, compile_s, run_s = run_closed_loop(setup, controller, params,
                                               scenario_config=scenarios)
    rows = window_means(result.y, setup.plant.tau, ((0.6 * t_final, t_final),))
    key = next(iter(rows[0]))
    return {"devices": devices, "integrator": setup.plant.integrator, "walk": args.walk,
            "compile_s": compile_s,
            "run_s": run_s, "states": int(result.y.shape[0]),
            "mean_y_late": [row[key] for row in rows],
            "evals_per_decision": float(
                np.asarray(result.n_evals)[:, config.features.horizon:].mean())}


def run_case(config: str, controller: str, overrides: dict, devices, states: int,
             chunk: int, walk: str) -> dict:
    command = [sys.executable, "-m", "benchmarks.scale", "--child", "--config", config,
               "--controller", controller, "--overrides", json.dumps(overrides),
               "--states", str(states), "--chunk", str(chunk), "--walk", walk]
    if devices is not None:
        command += ["--devices", str(devices)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"case {config} {overrides} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "scale.json")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    parser.add_argument("--paths", default="mlp,forest")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--config", help=argparse.SUPPRESS)
    parser.add_argument("--controller", help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--states", type=int, default=1000, help=argparse.SUPPRESS)
    parser.add_argument("--chunk", type=int, default=100, help=argparse.SUPPRESS)
    parser.add_argument("--devices", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--walk", default="record-carried", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args)), flush=True)
        return {}

    import jax
    import numpy as np

    from jaxmpc.config import load_config
    from jaxmpc.controller import make_controller
    from jaxmpc.experiment import enable_x64, fit_surrogate, prepare, prepare_learning_data
    from jaxmpc.persistence import save_controller, write_text_atomic

    enable_x64()
    load_start = os.getloadavg()
    sizes = {"mlp": (1000, 10000), "forest": (1000,)} if not args.quick else {
        "mlp": (4,), "forest": (4,)}
    chunk = 2 if args.quick else 100
    quick = {"forest": {"surrogate.forest.n_estimators": 5},
             "mlp": {"surrogate.mlp.max_epochs": 2, "surrogate.mlp.n_members": 2}}
    loop = {"closed_loop.t_final": 2.5} if args.quick else {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths.split(","):
            name = PATHS[path]
            config = load_config(ROOT / "configs" / f"{name}.toml")
            if args.quick:
                config = config.with_values({"excitation.n_samples": 3000, **loop,
                                             **quick[path]})
            setup = prepare(config)
            data = prepare_learning_data(setup, progress=False)
            fitted = fit_surrogate(data.learning_set, setup)
            controller = make_controller(config.controller, fitted.predict, setup.plant.u_lo,
                                         setup.plant.u_hi, setup.plant.n_y)
            saved = os.path.join(tmp, f"{name}.npz")
            save_controller(saved, controller, fitted.params)
            overrides = loop
            for states in sizes[path]:
                # 10,000 states only after: before, the suite measured 1,673 s (2026-12-13).
                cases = PATH_CASES[path] if states == sizes[path][0] else ("after",)
                measured = {}
                for case in cases:
                    settings = CASES[case]
                    case_overrides = {**overrides, "plant.options.integrator":
                                      settings["plant.options.integrator"]}
                    walk = settings["walk"] if path == "forest" else "none"  # no forest
                    measured[case] = run_case(name, saved, case_overrides, settings["devices"],
                                              states, chunk, walk)
                    print(f"{path} {states} {case}: {measured[case]['run_s']:.1f} s "
                          f"({measured[case]['devices']} device(s), "
                          f"{measured[case]['integrator']})", flush=True)
                row = {"path": path, "config": name, "states": states, "chunk": chunk,
                       "cases": measured}
                if "before" in measured:
                    before = np.asarray(measured["before"]["mean_y_late"])
                    after = np.asarray(measured["after"]["mean_y_late"])
                    row["speedup"] = measured["before"]["run_s"] / measured["after"]["run_s"]
                    if "old walk" in measured:  # the walk's own share, same plant and devices
                        row["walk_speedup"] = (measured["old walk"]["run_s"]
                                               / measured["after"]["run_s"])
                        row["walk_same_y"] = bool(np.array_equal(
                            measured["old walk"]["mean_y_late"], measured["after"]["mean_y_late"]))
                    row["max_abs_change_mean_y_late"] = float(np.max(np.abs(after - before)))
                    row["mean_y_late"] = {"before": float(before.mean()),
                                          "after": float(after.mean())}
                for case in measured.values():
                    case.pop("mean_y_late")
                rows.append(row)
    out = {
        "command": "python -m benchmarks.scale" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores, jax {jax.__version__}",
        "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
        "quick": args.quick,
        "rows": rows,
    }
    write_text_atomic(args.out, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
