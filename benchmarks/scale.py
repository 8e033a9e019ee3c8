"""Thousands of closed loops of the same fitted controllers, each size in a process of its own.

    python -m benchmarks.scale [--out benchmarks/scale.json] [--quick]

For each path (MLP: ``configs/mlp_dof2.toml``; forest: ``configs/paper_dof2.toml``) the
surrogate is trained once (:func:`jaxmpc.train`) and saved; every size then runs in a
subprocess of its own (the JAX CPU device count is fixed when a process's backend starts)
on the same controller: 1,000 (or 10,000) initial states (the plant's reference states and
random ones) x 500 samples, in chunks of 100 scenarios, with the library's defaults (one
JAX CPU device per core, the plant's ``integrator``). Wall times of the runs after
compilation (compile times beside them), the machine's load average at the start and the
end of the whole run.

The committed ``benchmarks/scale.json`` also holds the "before" cases of 2026-12-15 (the
Kvaerno5 plant on one device, and the node-indexed forest walk, since retired), measured in
the same run as their "after"; the docs render them from that file.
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


def child(args) -> dict:
    """One case in this process: pin the device count first, then run the closed loop."""
    from jaxmpc.closed_loop import use_cpu_cores

    devices = use_cpu_cores(args.devices)
    import numpy as np

    from jaxmpc.config import load_config
    from jaxmpc.persistence import load_controller
    from jaxmpc.pipeline import ClosedLoopConfig, prepare, run_closed_loop

    config = load_config(ROOT / "configs" / f"{args.config}.toml").with_values(
        json.loads(args.overrides))
    setup = prepare(config)
    controller, params = load_controller(args.controller)
    # The plant's reference states and random ones from its box, ``--states`` in all.
    t_final = config.closed_loop.t_final
    reference = setup.spec.initial_states[:args.states]
    scenarios = ClosedLoopConfig(t_final=t_final, seed=1,
                                 initial_states=tuple(map(tuple, reference)),
                                 n_random_states=args.states - len(reference), state_seed=11,
                                 chunk_size=args.chunk)
    result, compile_s, run_s = run_closed_loop(setup, controller, params,
                                               scenario_config=scenarios)
    return {"devices": devices, "integrator": setup.plant.integrator,
            "compile_s": compile_s,
            "run_s": run_s, "states": int(result.y.shape[0]),
            "evals_per_decision": float(
                np.asarray(result.n_evals)[:, config.features.horizon:].mean())}


def run_case(config: str, controller: str, overrides: dict, states: int, chunk: int) -> dict:
    command = [sys.executable, "-m", "benchmarks.scale", "--child", "--config", config,
               "--controller", controller, "--overrides", json.dumps(overrides),
               "--states", str(states), "--chunk", str(chunk)]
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
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args)), flush=True)
        return {}

    import jax

    from jaxmpc.config import load_config
    from jaxmpc.persistence import save_controller, write_text_atomic
    from jaxmpc.pipeline import enable_x64, train

    enable_x64()
    load_start = os.getloadavg()
    sizes = {"mlp": (1000, 10000), "forest": (1000,)} if not args.quick else {
        "mlp": (4,), "forest": (4,)}
    chunk = 2 if args.quick else 100
    loop = {"closed_loop.t_final": 2.5} if args.quick else {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths.split(","):
            name = PATHS[path]
            config = load_config(ROOT / "configs" / f"{name}.toml")
            if args.quick:
                config = config.with_values({"excitation.n_samples": 3000, **loop,
                                             **config.surrogate.registered_kind.smoke_overrides()})
            trained = train(config)
            saved = os.path.join(tmp, f"{name}.npz")
            save_controller(saved, trained.controller, trained.params)
            for states in sizes[path]:
                measured = run_case(name, saved, loop, states, chunk)
                print(f"{path} {states}: {measured['run_s']:.1f} s ({measured['devices']} "
                      f"device(s), {measured['integrator']})", flush=True)
                rows.append({"path": path, "config": name, "states": states, "chunk": chunk,
                             "cases": {"after": measured}})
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
