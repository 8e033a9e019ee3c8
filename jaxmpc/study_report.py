"""A study's summary: per variant, per data seed and over the seeds
([`summarise_study`][jaxmpc.study_report.summarise_study]), and its strip plot ([`plot_study`][jaxmpc.study_report.plot_study]). Its Markdown tables
(``study.md``, and the docs' study pages) are rendered by [`jaxmpc.report`][jaxmpc.report].
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from jaxmpc.config import ExperimentConfig
from jaxmpc.diagnostics import window_key, window_label
from jaxmpc.migrations import STUDY_FORMAT
from jaxmpc.results import RoundRecord, StudySummary
from jaxmpc.atomic import save_figure

#: The packages a study's numbers depend on, whose versions its summary records.
PACKAGES = ("jax", "jaxlib", "flax", "optax", "diffrax", "numpy", "scikit-learn")


def package_versions() -> dict[str, str | None]:
    """The installed version of each of `PACKAGES` (``None``: not installed). The
    project pins lower bounds only, so two installs can differ, and so can the numbers of
    a long closed loop: the summary says which install measured them."""
    from importlib import metadata

    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _spread(values) -> dict:
    values = np.asarray(values, float)
    return {"mean": float(values.mean()), "worst": float(values.min()),
            "best": float(values.max()), "spread": float(values.max() - values.min()),
            "std": float(values.std(ddof=1)) if values.size > 1 else 0.0}


#: What a study keeps of each `RoundRecord`.
_ROUND_KEYS = ("round", "kept", "check_before", "check_after", "check_states_held_out",
               "plant_samples", "test_mae", "candidates", "chosen")


def _round_summary(record: dict) -> dict:
    full = RoundRecord.from_json(record).to_json()
    return {k: full[k] for k in _ROUND_KEYS}


def summarise_study(config: ExperimentConfig, runs: dict) -> StudySummary:
    """Per variant: per data seed and over the seeds, from the runs' metrics
    ``{(variant, seed): RunMetrics}``. The headline is the last window."""
    study = config.study
    first = next(iter(runs.values()))
    windows = [window_key(study.metric, w) for w in study.windows]
    headline = windows[-1]
    references = first["references"]
    reference = study.reference or next(iter(references), "")
    variants = {}
    for name in study.variants:
        # Each variant against its own plant's reference (a family's members differ).
        own = runs[name, study.data_seeds[0]]["references"]
        threshold = (study.collapse_fraction * own[reference]) if reference else None
        seeds = []
        for seed in study.data_seeds:
            m = runs[name, seed]
            rows = m["per_state"]
            values = {w: [row[w] for row in rows] for w in windows}
            gaps = [row["mean_cost_gap"] for row in rows if row["mean_cost_gap"] is not None]
            worst = int(np.argmin(values[headline]))
            seeds.append({
                "data_seed": seed,
                "mean": {w: float(np.mean(v)) for w, v in values.items()},
                "worst": {w: float(np.min(v)) for w, v in values.items()},
                "worst_state": rows[worst]["initial_state"],
                "n_collapsed": (int(np.sum(np.asarray(values[headline]) < threshold))
                                if threshold is not None else None),
                "n_failed": int(sum(row["failed"] for row in rows)),
                "mean_cost_gap": float(np.mean(gaps)) if gaps else None,
                "plant_samples": m["data"]["plant_samples"],
                "guarded_steps": m["guarded_steps"],
                "trust_shrunk_steps": m["trust_shrunk_steps"],
                "per_state": values[headline],
                # What iterative learning ran and kept (round 0: the candidate fits).
                "rounds": [_round_summary(r) for r in m["data"]["iterate_rounds"]],
                "test_mae": m["surrogate"]["test_mae"],
                "closed_loop_s": m["timing"]["closed_loop_s"],
                "fit_s": m["timing"]["fit_s"],
            })
        over = {w: _spread([s["mean"][w] for s in seeds]) for w in windows}
        variants[name] = {
            "overrides": study.variants[name],
            "references": own,
            "seeds": seeds,
            "over_seeds": over,
            "worst_scenario": float(min(s["worst"][headline] for s in seeds)),
            "n_collapsed": (sum(s["n_collapsed"] for s in seeds)
                            if threshold is not None else None),
            "max_plant_samples": max(s["plant_samples"] for s in seeds),
            # The variant's search in words (runs of metrics before it have none).
            "search": runs[name, study.data_seeds[0]].get("search"),
        }
    return StudySummary(
        format=STUDY_FORMAT,
        name=config.name,
        plant=first["plant"],
        study=json.loads(json.dumps(dataclasses.asdict(study))),
        n_states=len(first["per_state"]),
        initial_states=first["initial_states"],
        windows=[list(w) for w in study.windows],
        headline=headline,
        references=references,
        reference=reference,
        collapse_threshold=(study.collapse_fraction * references[reference]
                            if reference else None),
        config=config.to_dict(),
        packages=package_versions(),
        variants=variants,
    )


def plot_study(summary: dict, path: str | Path, extra_lines: dict | None = None) -> None:
    """A strip plot per variant of every scenario's headline mean, coloured by data seed,
    with each seed's mean, the spec's reference values and ``extra_lines`` (``{label:
    value}``, e.g. a perfect-model yardstick)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["variants"])
    fig, ax = plt.subplots(figsize=(max(5.0, 1.8 * len(names) + 2), 4))
    rng = np.random.default_rng(0)  # jitter only
    for i, name in enumerate(names):
        seeds = summary["variants"][name]["seeds"]
        for j, s in enumerate(seeds):
            x = i + (j - (len(seeds) - 1) / 2) * 0.12
            values = np.asarray(s["per_state"])
            ax.scatter(x + rng.uniform(-0.03, 0.03, values.size), values, s=8, alpha=0.6,
                       color=f"C{j}", label=f"seed {s['data_seed']}" if i == 0 else None)
            ax.plot([x - 0.05, x + 0.05], [values.mean()] * 2, color="k", lw=1.5)
    lines = {**summary["references"], **(extra_lines or {})}
    for k, (ref, value) in enumerate(lines.items()):
        ax.axhline(value, color="grey", ls=("--", ":", "-.")[k % 3], lw=1, label=ref)
    ax.set_xticks(range(len(names)), names, rotation=15, fontsize=8)
    metric = "mean y" if summary["study"]["metric"] == "mean_y" else "value (-cost)"
    ax.set_ylabel(f"{metric} over {window_label(summary['headline'])} per scenario")
    ax.set_title(f"{summary['name']}: {len(summary['study']['data_seeds'])} data seeds x "
                 f"{summary['n_states']} initial states", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)  # atomic: a killed run never leaves half a figure
    plt.close(fig)


def with_yardstick(summary: StudySummary, yardstick: dict) -> StudySummary:
    """``summary`` with ``yardstick`` (``{"name", "average", "per_state", "run_s"}`` on the
    study's states and windows) as its ``perfect_model``, and each seed's fraction of it."""
    headline = summary.headline
    variants = {name: {**variant, "seeds": [
        {**seed, "fraction_of_perfect_model": seed["mean"][headline]
         / yardstick["average"][headline]} for seed in variant["seeds"]]}
        for name, variant in summary.variants.items()}
    return summary.replace(perfect_model=yardstick, variants=variants)
