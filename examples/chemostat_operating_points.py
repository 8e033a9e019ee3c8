"""Where a chemostat family study's closed loops operate: per scenario its productivity
against the member's best constant input, and its long-run dilution rate against the best
constant one ``D*`` and the box's upper edge, read back from the study's run folders.

    python examples/chemostat_operating_points.py ARTIFACT RUNS [--out PATH]

``ARTIFACT`` is the study's ``--artifact`` JSON (its family, members and run folders) and
``RUNS`` its ``--out`` folder. A scenario below 0.98 of its best constant input is
*under-diluted* when its mean dilution rate over the headline window is below ``0.99 D*``
(the learned cost's pessimism keeps it away from the washout edge), *over-diluted* when above
``1.01 D*`` (towards washout, or held at the box's edge while the biomass recovers), and *at
D\\** otherwise (the loss is then the biomass's slow approach, not the operating point).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from jaxmpc.atomic import write_text_atomic
from jaxmpc.plants.chemostat import ChemostatParameters

#: A scenario short of its best constant input by more than this is classified.
SHORTFALL = 0.98
#: The band around ``D*`` (a fraction of it) a long-run dilution rate is "at D*" within.
BAND = 0.01


def operating_point(u, y, parameters: ChemostatParameters, start: int, end: int) -> dict:
    """One closed loop's long-run operating point over samples ``[start, end)``.

    Args:
        u: ``(T,)`` the applied dilution rates; ``y``: ``(T,)`` the biomass.
        parameters: the member's kinetics and box.

    Returns:
        ``{"fraction", "dilution_of_best", "at_upper_edge", "regime"}``: the mean
        productivity ``D X`` over the window as a fraction of the best constant input's, the
        mean dilution rate as a fraction of ``D*``, the share of the window's samples at the
        box's upper edge, and ``"under-diluted"``, ``"over-diluted"``, ``"at D*"`` or
        ``"within 0.98"``.
    """
    u, y = np.asarray(u[start:end], float), np.asarray(y[start:end], float)
    best_d = parameters.best_constant_dilution()
    fraction = float(np.mean(u * y) / parameters.best_constant_productivity())
    dilution = float(np.mean(u) / best_d)
    edge = float(np.mean(u >= parameters.d_hi - 1e-6 * (parameters.d_hi - parameters.d_lo)))
    regime = ("within 0.98" if fraction >= SHORTFALL else "under-diluted"
              if dilution < 1 - BAND else "over-diluted" if dilution > 1 + BAND else "at D*")
    return {"fraction": fraction, "dilution_of_best": dilution, "at_upper_edge": edge,
            "regime": regime}


def operating_points(artifact: dict, runs: Path) -> dict:
    """Every scenario of a family study artifact's runs (those found under ``runs``), and per
    variant the count of scenarios in each regime."""
    members, folders = artifact["family"]["members"], artifact["study"]["folders"]
    (start_t, end_t), = artifact["windows"][-1:]
    rows, counts = [], {}
    for name, result in artifact["variants"].items():
        variant, member = artifact["family"]["runs"][name]
        parameters = ChemostatParameters(**members[member])
        for seed in result["seeds"]:
            run = runs / folders[name] / f"seed_{seed['data_seed']}"
            if not (run / "closed_loop.npz").is_file():
                continue
            tau = json.loads((run / "metrics.json").read_text())["tau"]
            record = np.load(run / "closed_loop.npz")
            start, end = int(round(start_t / tau)), int(round(end_t / tau))
            for state, (u, y) in enumerate(zip(record["u"][:, :, 0], record["y"][:, :, 0])):
                point = operating_point(u, y, parameters, start, end)
                rows.append({"variant": variant, "member": member,
                             "data_seed": seed["data_seed"], "state": state,
                             "d_hi_of_washout": parameters.d_hi / parameters.washout_dilution,
                             **point})
                tally = counts.setdefault(variant, {})
                tally[point["regime"]] = tally.get(point["regime"], 0) + 1
    return {"artifact": artifact["name"], "window": [start_t, end_t], "shortfall": SHORTFALL,
            "band": BAND, "counts": counts, "scenarios": rows}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("artifact", type=Path)
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if not args.artifact.is_file():
        parser.error(f"artifact {args.artifact}: no such file")
    if not args.runs.is_dir():
        parser.error(f"runs {args.runs}: no such folder")
    artifact = json.loads(args.artifact.read_text())
    if not artifact.get("family"):
        parser.error(f"artifact {args.artifact}: not a family study (no 'family')")
    summary = operating_points(artifact, args.runs)
    if not summary["scenarios"]:
        parser.error(f"runs {args.runs}: none of the artifact's run folders is there")
    summary["command"] = ("python examples/chemostat_operating_points.py "
                          f"{args.artifact} {args.runs}"
                          + (f" --out {args.out}" if args.out else ""))
    if args.out:
        write_text_atomic(args.out, json.dumps(summary, indent=2))
    for variant, tally in summary["counts"].items():
        print(f"{variant}: " + ", ".join(f"{k} {v}" for k, v in sorted(tally.items())))
    worst = sorted(summary["scenarios"], key=lambda row: row["fraction"])[:10]
    for row in worst:
        print(f"{row['fraction']:.3f} {row['variant']} | {row['member']} seed "
              f"{row['data_seed']} state {row['state']}: D {row['dilution_of_best']:.3f} D*, "
              f"{row['at_upper_edge']:.0%} at the upper edge ({row['d_hi_of_washout']:.3f} of "
              f"washout)")


if __name__ == "__main__":
    main()
