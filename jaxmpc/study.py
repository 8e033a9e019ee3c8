"""A setting judged as a distribution: data seeds x initial states, never one draw.

One run of the pipeline is one draw: one excitation record, one surrogate initialisation,
one data split, a handful of initial states. A lever that helps on that draw can hurt on the
next (the winner's curse of tuning on one seed). :func:`run_study` runs every variant of a
config (``[study] variants``) on the same ``data_seeds`` x initial states, each run a full
:func:`jaxmpc.experiment.run_experiment`, and reports per seed (mean over the states, the
worst state, the collapsed scenarios, the signed cost gap, the plant samples used for
learning) and over the seeds (mean, worst seed, spread)::

    config = load_config("configs/beyond_steady.toml")
    summary = run_study(config, "runs/beyond_steady_study")

Each run lands in ``<out>/<variant>/seed_<s>/``; a run whose ``metrics.json`` exists with the
same config is reused (``metrics.json`` is written last and atomically, so it marks a
complete run), so an interrupted study resumes where it stopped. ``study.json`` (and
``study.md``, ``study.png``) are written last, atomically.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np

from jaxmpc._version import code_version
from jaxmpc.config import ExperimentConfig, config_from_dict, set_dotted
from jaxmpc.diagnostics import window_key, window_label
from jaxmpc.experiment import Setup, check_output_dir, prepare, run_experiment
from jaxmpc.persistence import save_figure, write_bytes_atomic, write_text_atomic

__all__ = ["seeded_config", "study_setups", "run_study", "study", "summarise_study",
           "study_table", "plot_study", "STUDY_FORMAT"]

STUDY_FORMAT = 1


def seeded_config(config: ExperimentConfig, data_seed: int, spec=None) -> ExperimentConfig:
    """``config`` as one run of its study: the data seed in the excitation, the data split,
    the surrogate (when its settings have a ``seed``) and the iterative rounds (offset from
    the config's), and the study's scenarios and windows in ``[closed_loop]``. ``spec``: the
    plant spec (for its reference initial states); built from the config if ``None``."""
    study = config.study
    data = config.to_dict()
    data.pop("study", None)
    data.pop("sweep", None)
    kind = config.surrogate.kind
    set_dotted(data, "excitation.seed", data_seed)
    set_dotted(data, "learning.split_seed", data_seed)
    if "seed" in {f.name for f in dataclasses.fields(config.surrogate.settings)}:
        set_dotted(data, f"surrogate.{kind}.seed", data_seed)
    set_dotted(data, "iterate.seed", config.iterate.seed + 1000 * data_seed)
    if spec is None:
        spec = prepare(config).spec
    listed = [list(map(float, x)) for x in spec.initial_states] if study.spec_states else []
    closed = data.setdefault("closed_loop", {})
    closed.update({"t_final": study.t_final, "initial_states": listed,
                   "n_random_states": study.n_random_states, "state_seed": study.state_seed,
                   "windows": [list(w) for w in study.windows]})
    for key in ("state_grid", "seeds"):
        closed.pop(key, None)
    data["name"] = f"{config.name}_seed{data_seed}"
    return config_from_dict(data, config.base_dir)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", name).strip("_") or "variant"


def study_setups(config: ExperimentConfig) -> dict[tuple[str, int], Setup]:
    """Every run of the study, ``{(variant, data_seed): Setup}``, each validated (plant,
    cost, scenarios) before any data are generated."""
    study = config.study
    if not study.data_seeds:
        raise ValueError("study.data_seeds is empty: the config has no [study]")
    setups = {}
    for name, overrides in study.variants.items():
        try:
            variant = config.with_values(overrides)
        except ValueError as err:
            raise ValueError(f"study.variants.{name}: {err}") from err
        spec = prepare(variant).spec
        for seed in study.data_seeds:
            setups[name, seed] = prepare(seeded_config(variant, seed, spec))
    reference = study.reference
    spec_refs = next(iter(setups.values())).spec.references
    if reference and reference not in spec_refs:
        raise ValueError(f"study.reference = {reference!r} is not a reference value of the "
                         f"plant spec ({sorted(spec_refs)})")
    return setups


def _run_path(out: Path, variant: str, seed: int) -> Path:
    """Where the run of ``variant`` on ``seed`` lands in a study's folder."""
    return out / _slug(variant) / f"seed_{seed}"


def _reuse(path: Path, setup: Setup) -> dict | None:
    """The metrics of a complete earlier run at ``path`` of the same config by the same code
    (:func:`jaxmpc._version.code_version`), if any."""
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    same = (metrics.get("config") == json.loads(json.dumps(setup.config.to_dict()))
            and metrics.get("code") == code_version())
    return metrics if same else None


#: The packages a study's numbers depend on, whose versions its summary records.
PACKAGES = ("jax", "jaxlib", "flax", "optax", "diffrax", "numpy", "scikit-learn")


def package_versions() -> dict[str, str | None]:
    """The installed version of each of :data:`PACKAGES` (``None``: not installed). The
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


def _shared(table: dict) -> dict:
    """A config table as JSON gives it back, without its study's variants (what every
    variant of the study shares)."""
    shared = json.loads(json.dumps(table))
    shared.get("study", {}).pop("variants", None)
    return shared


def earlier_variants(config: ExperimentConfig, earlier: dict) -> dict[str, dict]:
    """The variants of an earlier study summary ``earlier`` (what :func:`summarise_study`
    returned, e.g. a committed artifact) that ``config.study`` would run exactly: the same
    summary format, the same config in every section (the study's seeds, states and windows
    included) but the list of variants, and the same overrides. ``{name: variant summary}``;
    empty when the configs differ. This lets a study grow by a variant when the run folders
    of the others are gone, without rerunning them."""
    if earlier.get("format") != STUDY_FORMAT:
        return {}
    if _shared(earlier.get("config", {})) != _shared(config.to_dict()):
        return {}
    wanted = json.loads(json.dumps(config.study.variants))
    return {name: variant for name, variant in earlier.get("variants", {}).items()
            if name in wanted and variant.get("overrides") == wanted[name]}


def complete_variants(config: ExperimentConfig, out_dir: str | Path,
                      setups: dict | None = None) -> list[str]:
    """The variants of ``config.study`` whose every data seed has a complete run of the same
    config in ``out_dir`` (what :func:`run_study` would reuse). ``setups``: the study's
    :func:`study_setups`, when already made."""
    setups = study_setups(config) if setups is None else setups
    out = Path(out_dir)
    return [name for name in config.study.variants
            if all(_reuse(_run_path(out, name, seed), setups[name, seed]) is not None
                   for seed in config.study.data_seeds)]


def run_task(table: dict, base_dir: str, path: str) -> dict:
    """One ``(variant, data seed)`` run of a study, as a task (a worker process of a cluster,
    or this one): the run's config table, its folder; returns its metrics. In a fresh worker
    process the CPU is first split into the config's devices (a scenario's numbers do not
    depend on it)."""
    from jaxmpc.closed_loop import use_cpu_cores

    config = config_from_dict(table, base_dir)
    use_cpu_cores(config.closed_loop.cpu_devices or None)  # no-op once JAX has started
    return run_experiment(config, path, progress=False, plots=False, force=True)


def run_study(config: ExperimentConfig, out_dir: str | Path, progress: bool = True,
              resume: bool = True, plots: bool = True, client=None,
              setups: dict | None = None) -> dict:
    """Run every ``(variant, data seed)`` of ``config.study`` (a full pipeline run each) and
    write ``study.json`` / ``study.md`` / ``study.png`` to ``out_dir``. Returns the summary
    (:func:`summarise_study`). ``resume``: reuse a complete earlier run of the same config and
    code. ``client``: a ``distributed.Client`` whose workers run the runs as tasks (a
    killed worker's task is run again elsewhere); ``None``: one after another here. The
    numbers are the same either way. ``setups``: :func:`study_setups` of a study with these
    variants or more, when already made (each setup checks a run against its plant, which
    for an ``auto`` integrator means solving the plant)."""
    if setups is None:
        setups = study_setups(config)  # everything checked before the first run
    setups = {(name, seed): setups[name, seed] for name in config.study.variants
              for seed in config.study.data_seeds}
    out = check_output_dir(out_dir, force=True)  # a study resumes into its folder
    out.mkdir(parents=True, exist_ok=True)
    runs, todo = {}, {}
    for (name, seed), setup in setups.items():
        path = _run_path(out, name, seed)
        metrics = _reuse(path, setup) if resume else None
        if metrics is None:
            todo[name, seed] = (setup, path)
        else:
            runs[name, seed] = metrics
    if client is None:
        for (name, seed), (setup, path) in todo.items():
            if progress:
                print(f"study: {name}, data seed {seed} ...")
            runs[name, seed] = run_experiment(setup, path, progress=progress, plots=False,
                                              force=True)
    elif todo:
        futures = {key: client.submit(run_task, setup.config.to_dict(), setup.config.base_dir,
                                      str(path.resolve()), key=f"{_slug(key[0])}-seed-{key[1]}",
                                      pure=False)
                   for key, (setup, path) in todo.items()}
        if progress:
            print(f"study: {len(futures)} runs on {len(client.scheduler_info()['workers'])} "
                  f"worker(s) ({len(runs)} reused)")
        for key, future in futures.items():
            runs[key] = future.result()
    runs = {key: runs[key] for key in setups}  # the study's order
    summary = summarise_study(config, runs)
    write_text_atomic(out / "study.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "study.md", study_table(summary))
    if plots:
        plot_study(summary, out / "study.png")
    return summary


def check_workers(workers, required: bool = False) -> None:
    """``ValueError`` unless ``workers`` is an integer >= 1 (or ``None``, when not
    ``required``)."""
    if workers is None and not required:
        return
    if workers is None or isinstance(workers, bool) or not isinstance(workers, int) \
            or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1; got {workers!r}")


def study_client(workers: int | None = None, scheduler: str | None = None):
    """A ``distributed.Client`` for a study: on a running cluster (``scheduler``: its
    address, ``tcp://host:8786``) or on ``workers`` local worker processes (one thread
    each; each run is a whole pipeline). Needs ``pip install "jaxmpc[cluster]"``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ValueError("--workers / --scheduler need Dask's distributed scheduler: "
                         "pip install 'jaxmpc[cluster]'") from err
    if scheduler:
        return Client(scheduler)
    check_workers(workers, required=True)
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster)


def _spread(values) -> dict:
    values = np.asarray(values, float)
    return {"mean": float(values.mean()), "worst": float(values.min()),
            "best": float(values.max()), "spread": float(values.max() - values.min()),
            "std": float(values.std(ddof=1)) if values.size > 1 else 0.0}


_ROUND_KEYS = ("round", "kept", "held_out_before", "held_out_after", "plant_samples",
               "candidates", "chosen")


def summarise_study(config: ExperimentConfig, runs: dict) -> dict:
    """Per variant: per data seed and over the seeds, from the runs' metrics
    ``{(variant, seed): metrics}``. The headline is the last window."""
    study = config.study
    first = next(iter(runs.values()))
    windows = [window_key(study.metric, w) for w in study.windows]
    headline = windows[-1]
    references = first["references"]
    reference = study.reference or next(iter(references), "")
    threshold = (study.collapse_fraction * references[reference]) if reference else None
    variants = {}
    for name in study.variants:
        seeds = []
        for seed in study.data_seeds:
            m = runs[name, seed]
            rows = m["per_state"]
            values = {w: [row[w] for row in rows] for w in windows}
            gaps = [row["mean_cost_gap"] for row in rows if row.get("mean_cost_gap") is not None]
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
                "trust_shrunk_steps": m.get("trust_shrunk_steps", 0),
                "per_state": values[headline],
                # What iterative learning ran and kept (round 0: the candidate fits).
                "rounds": [{k: r[k] for k in _ROUND_KEYS if k in r}
                           for r in m["data"].get("iterate_rounds", [])],
                "closed_loop_s": m["timing"]["closed_loop_s"],
                "fit_s": m["timing"]["fit_s"],
            })
        over = {w: _spread([s["mean"][w] for s in seeds]) for w in windows}
        variants[name] = {
            "overrides": study.variants[name],
            "seeds": seeds,
            "over_seeds": over,
            "worst_scenario": float(min(s["worst"][headline] for s in seeds)),
            "n_collapsed": (sum(s["n_collapsed"] for s in seeds)
                            if threshold is not None else None),
            "max_plant_samples": max(s["plant_samples"] for s in seeds),
        }
    return {
        "format": STUDY_FORMAT,
        "name": config.name,
        "plant": first["plant"],
        "study": json.loads(json.dumps(dataclasses.asdict(study))),
        "n_states": len(first["per_state"]),
        "initial_states": first["initial_states"],
        "windows": [list(w) for w in study.windows],
        "headline": headline,
        "references": references,
        "reference": reference,
        "collapse_threshold": threshold,
        "config": config.to_dict(),
        "packages": package_versions(),
        "variants": variants,
    }


def study_table(summary: dict) -> str:
    """A Markdown table: one row per variant and data seed, then the distribution over the
    seeds, headline window first."""
    metric = summary["study"]["metric"]
    headline = summary["headline"]
    others = [window_key(metric, w) for w in summary["windows"]][:-1]
    name = "mean y" if metric == "mean_y" else "value"
    label = window_label
    ref = summary["references"].get(summary["reference"])
    lines = [f"{summary['name']}: {summary['n_states']} initial states per seed; headline "
             f"{label(headline)}" + (f"; {summary['reference']} = {ref:g}" if ref else ""), "",
             f"| variant | data seed | {name} {label(headline)} | worst state | collapsed | "
             + " | ".join(f"{name} {label(w)}" for w in others)
             + " | cost gap (realised - predicted) | plant samples |",
             "|---" * (7 + len(others)) + "|"]
    for name, v in summary["variants"].items():
        for s in v["seeds"]:
            gap = "" if s["mean_cost_gap"] is None else f"{s['mean_cost_gap']:+.4f}"
            lines.append(f"| {name} | {s['data_seed']} | {s['mean'][headline]:.4f} | "
                         f"{s['worst'][headline]:.4f} | {s['n_collapsed']} | "
                         + " | ".join(f"{s['mean'][w]:.4f}" for w in others)
                         + f" | {gap} | {s['plant_samples']:,} |")
        o = v["over_seeds"][headline]
        lines.append(f"| **{name}** | **over seeds** | **{o['mean']:.4f}** (worst seed "
                     f"{o['worst']:.4f}, spread {o['spread']:.4f}) | {v['worst_scenario']:.4f}"
                     f" | {v['n_collapsed']} | "
                     + " | ".join(f"{v['over_seeds'][w]['mean']:.4f}" for w in others)
                     + " | | |")
    return "\n".join(lines) + "\n"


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


def _with_yardstick(summary: dict, yardstick: dict) -> dict:
    """``summary`` with ``yardstick`` (``{"name", "average", "per_state", "run_s"}`` on the
    study's states and windows) as its ``perfect_model``, and each seed's fraction of it."""
    headline = summary["headline"]
    summary = {**summary, "perfect_model": yardstick}
    for variant in summary["variants"].values():
        for seed in variant["seeds"]:
            seed["fraction_of_perfect_model"] = (seed["mean"][headline]
                                                 / yardstick["average"][headline])
    return summary


def _same_scenarios(earlier: dict, summary: dict) -> bool:
    return (earlier.get("initial_states") == summary["initial_states"]
            and earlier.get("windows") == summary["windows"])


def study(config: ExperimentConfig, out_dir: str | Path, *, variants=None, data_seeds=None,
          keep_from: dict | None = None, reference_from: dict | None = None,
          reference_run=None, artifact: str | Path | None = None, resume: bool = True,
          plots: bool = True, progress: bool = True, workers: int | None = None,
          scheduler: str | None = None) -> dict:
    """The study of ``config`` as ``jaxmpc study`` runs it; returns its summary, also
    written to ``out_dir/study.json`` (``study.md``, ``study.png``) and, with ``artifact``,
    copied there (and its figure beside it, ``.png``).

    * ``data_seeds``: run on these seeds instead of ``[study] data_seeds``.
    * ``variants``: run only these (names of ``[study] variants``); the summary also reports
      every other variant already complete in ``out_dir`` or in ``keep_from``.
    * ``keep_from``: an earlier summary (e.g. a committed artifact) whose variants that the
      config would run exactly (:func:`earlier_variants`) are reported instead of run.
    * ``workers`` / ``scheduler``: run the runs as tasks on that many local worker processes
      or on a running Dask cluster (:func:`study_client`), started after every check.
    * ``reference_from``: an earlier summary whose ``perfect_model`` yardstick is reported
      when it was run on the same states and windows; ``reference_run(config, states)``
      computes one otherwise (``None``: no yardstick). Both add each seed's
      ``fraction_of_perfect_model``.

    Everything is checked before the first run (``ValueError`` naming the option)."""
    check_workers(workers)
    if data_seeds:
        try:
            config = config.with_value("study.data_seeds", list(data_seeds))
        except ValueError as err:
            raise ValueError(f"--data-seeds: {err}") from err
    setups = study_setups(config)  # every run checked before the first, once
    out = check_output_dir(out_dir, force=True)  # a study resumes into its folder
    kept = earlier_variants(config, keep_from) if keep_from else {}
    if variants:
        unknown = sorted(set(variants) - set(config.study.variants))
        if unknown:
            raise ValueError(f"--variants: no such variant(s) in [study]: {unknown}")
        done = set(complete_variants(config, out, setups)) | set(kept)
        config = config.with_value("study.variants", {
            name: overrides for name, overrides in config.study.variants.items()
            if name in variants or name in done})
    to_run = {name: overrides for name, overrides in config.study.variants.items()
              if name not in kept}
    if to_run:
        distributed = workers is not None or scheduler is not None
        client = study_client(workers, scheduler) if distributed else None
        try:
            summary = run_study(config.with_value("study.variants", to_run), out,
                                progress=progress, resume=resume, plots=False, client=client,
                                setups=setups)
        finally:
            if client is not None:
                client.close()
    else:  # everything reported from keep_from: the summary's frame from it
        summary = {k: v for k, v in keep_from.items() if k not in ("perfect_model",)}
    summary["variants"] = {name: kept.get(name) or summary["variants"][name]
                           for name in config.study.variants}
    summary["study"]["variants"] = json.loads(json.dumps(config.study.variants))
    summary["config"] = config.to_dict()
    earlier = (reference_from or {}).get("perfect_model")
    if earlier and _same_scenarios(reference_from, summary):
        summary = _with_yardstick(summary, earlier)
    elif reference_run is not None:
        summary = _with_yardstick(summary, reference_run(config, summary["initial_states"]))
    write_text_atomic(out / "study.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "study.md", study_table(summary))
    if plots:
        extra = ({"perfect model": summary["perfect_model"]["average"][summary["headline"]]}
                 if "perfect_model" in summary else None)
        plot_study(summary, out / "study.png", extra_lines=extra)
    if artifact is not None:
        artifact = Path(artifact)
        write_text_atomic(artifact, json.dumps(summary, indent=2))
        if plots:
            write_bytes_atomic(artifact.with_suffix(".png"), (out / "study.png").read_bytes())
    return summary
