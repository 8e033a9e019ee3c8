"""Command line: ``jaxmpc run [CONFIG] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "paper_dof2.toml"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="jaxmpc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="data generation, fitting and batched closed loop")
    run.add_argument("config", nargs="?", default=None,
                     help="TOML config (default: configs/paper_dof2.toml, else built-in defaults)")
    run.add_argument("--out", default=None, help="output folder (default: runs/<config name>)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    args = parser.parse_args(argv)

    from jaxmpc.config import ExperimentConfig, load_config
    from jaxmpc.experiment import run_experiment, run_sweep

    try:
        if args.config is not None:
            config = load_config(args.config)
        elif DEFAULT_CONFIG.is_file():
            config = load_config(DEFAULT_CONFIG)
        else:
            config = ExperimentConfig()
    except ValueError as err:
        print(f"jaxmpc: bad config: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / config.name
    if config.sweep.parameter:
        run_sweep(config, out, plots=not args.no_plots)
    else:
        run_experiment(config, out, plots=not args.no_plots)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
