"""Scenarios at scale, before and after the bounded CPU wave: 1,000 closed loops of one
fitted controller, all at once and in chunks of 100 scenarios.

    python -m benchmarks.waves --before-src <checkout before the change> [--rounds 2]

For each path (MLP: ``configs/mlp_dof2.toml``; forest: ``configs/paper_dof2.toml``) the
surrogate is trained once and saved; each case then runs in a fresh process on the same
controller, states, warm-ups and keys: the code of ``--before-src`` (whose default wave is
half the batch, so that a chunk of 100 scenarios becomes one wave of 500 on one device
while the other core idles) and this checkout, each with ``chunk_size`` 0 and 100. Sides
and chunkings alternate in every round. Every case records its run and compile times and
each scenario's mean output over [6, 10]; the artifact compares the after side's chunked
and unchunked decisions, and the before and after sides' figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PATHS = {"mlp": "mlp_dof2", "forest": "paper_dof2"}
CHUNKS = (0, 100)


def child(args) -> dict:
    """One case in this process: the library's default devices, then the closed loop."""
    from jaxmpc.closed_loop import use_cpu_cores

    use_cpu_cores()
    import numpy as np

    from jaxmpc.config import load_config
    from jaxmpc.persistence import load_controller
    from jaxmpc.pipeline import ClosedLoopConfig, prepare, run_closed_loop

    config = load_config(ROOT / "configs" / f"{args.config}.toml")
    setup = prepare(config)
    controller, params = load_controller(args.controller)
    reference = setup.spec.initial_states
    scenarios = ClosedLoopConfig(t_final=config.closed_loop.t_final, seed=1,
                                 initial_states=tuple(map(tuple, reference)),
                                 n_random_states=args.states - len(reference), state_seed=11,
                                 chunk_size=args.chunk)
    result, compile_s, run_s = run_closed_loop(setup, controller, params,
                                               scenario_config=scenarios)
    tau = setup.plant.tau
    window = slice(int(round(6.0 / tau)), int(round(10.0 / tau)))
    return {"compile_s": compile_s, "run_s": run_s,
            "mean_y_6_10": np.asarray(result.y)[:, window, 0].mean(axis=1).tolist(),
            "u_checksum": float(np.asarray(result.u, dtype=np.float64).sum())}


def run_case(source: Path, config: str, controller: str, states: int, chunk: int) -> dict:
    """One case in a fresh process, the package imported from ``source``."""
    env = {**os.environ, "PYTHONPATH": str(source)}
    command = [sys.executable, str(Path(__file__).resolve()), "--child", "--config", config,
               "--controller", controller, "--states", str(states), "--chunk", str(chunk)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"case {config} chunk {chunk} from {source} failed:\n"
                           f"{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, help="a checkout of the code before")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--states", type=int, default=1000)
    parser.add_argument("--paths", default="mlp,forest")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "waves.json")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--config", help=argparse.SUPPRESS)
    parser.add_argument("--controller", help=argparse.SUPPRESS)
    parser.add_argument("--chunk", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args)), flush=True)
        return {}
    if args.before_src is None or not (args.before_src / "jaxmpc").is_dir():
        raise ValueError(f"--before-src must be a checkout holding jaxmpc/; got "
                         f"{args.before_src!r}")

    import numpy as np

    from jaxmpc.config import load_config
    from jaxmpc.persistence import save_controller, write_text_atomic
    from jaxmpc.pipeline import enable_x64, train

    from benchmarks.bench import machine_description

    enable_x64()
    load_start = os.getloadavg()
    sides = {"before": args.before_src.resolve(), "after": ROOT}
    paths = {}
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths.split(","):
            name = PATHS[path]
            trained = train(load_config(ROOT / "configs" / f"{name}.toml"))
            saved = os.path.join(tmp, f"{name}.npz")
            save_controller(saved, trained.controller, trained.params)
            runs = {f"{side}, chunk {chunk}": [] for side in sides for chunk in CHUNKS}
            for round_ in range(args.rounds):
                for chunk in CHUNKS:
                    for side, source in sides.items():
                        measured = run_case(source, name, saved, args.states, chunk)
                        runs[f"{side}, chunk {chunk}"].append(measured)
                        print(f"{path} round {round_}: {side}, chunk {chunk}: "
                              f"{measured['run_s']:.1f} s", flush=True)
            means = {case: np.asarray(r[0]["mean_y_6_10"]) for case, r in runs.items()}
            paths[path] = {
                "config": name,
                "run_s": {case: [r["run_s"] for r in rs] for case, rs in runs.items()},
                "compile_s": {case: [r["compile_s"] for r in rs] for case, rs in runs.items()},
                "mean_y_6_10": {case: float(m.mean()) for case, m in means.items()},
                # Chunks must not move a decision: every number of the after side's runs.
                "after_chunked_equals_whole": bool(
                    np.array_equal(means["after, chunk 0"], means["after, chunk 100"])
                    and runs["after, chunk 0"][0]["u_checksum"]
                    == runs["after, chunk 100"][0]["u_checksum"]),
                "largest_change_of_a_state": float(np.max(np.abs(
                    means["after, chunk 0"] - means["before, chunk 0"]))),
            }
    out = {
        "command": f"python -m benchmarks.waves --before-src <checkout before the change> "
                   f"--rounds {args.rounds}",
        "date": time.strftime("%Y-%m-%d"),
        "machine": machine_description(),
        "states": args.states,
        "rounds": args.rounds,
        "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
        "paths": paths,
    }
    write_text_atomic(args.out, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
