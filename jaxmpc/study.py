"""A setting judged as a distribution: data seeds x initial states, never one draw.

One run of the pipeline is one draw: one excitation record, one surrogate initialisation,
one data split, a handful of initial states. A lever that helps on that draw can hurt on the
next (the winner's curse of tuning on one seed). [`run_study`][jaxmpc.study.run_study] runs every variant of a
config (``[study] variants``) on the same ``data_seeds`` x initial states, each run a full
[`jaxmpc.experiment.run_experiment`][jaxmpc.experiment.run_experiment], and reports per seed (mean over the states, the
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

import json
from pathlib import Path

from jaxmpc._version import code_version
from jaxmpc.config import ExperimentConfig, config_from_dict, set_dotted
from jaxmpc.experiment import run_experiment
from jaxmpc.pipeline import Setup, prepare
from jaxmpc.outputs import (
    check_inside,
    check_output_file,
    check_output_folder,
    folder_names,
    output_lock,
)
from jaxmpc.atomic import write_bytes_atomic, write_text_atomic
from jaxmpc.study_cluster import RunProgress, check_scheduler, check_workers, study_client
from jaxmpc.report import family_table, study_table
from jaxmpc.results import RunMetrics, StudySummary
from jaxmpc.study_family import chosen_runs, family_config, family_summary
from jaxmpc.migrations import STUDY_FORMAT
from jaxmpc.study_report import (
    plot_study,
    summarise_study,
    with_yardstick,
)

__all__ = ["seeded_config", "study_setups", "run_study", "study", "summarise_study",
           "study_table", "plot_study", "STUDY_FORMAT"]


def data_seed_overrides(config: ExperimentConfig, data_seed: int) -> dict:
    """Every seed site a data seed sets, ``{"section.key": value}``: the excitation's, the
    data split's, the fit's (when the method's settings have a seed) and the iterative
    rounds' (offset from the config's). What a study changes per data seed but its
    scenarios, for a run of one seed outside a study (``config.with_values``)."""
    overrides = {"excitation.seed": data_seed, "learning.split_seed": data_seed,
                 "iterate.seed": config.iterate.seed + 1000 * data_seed}
    fit_seed = config.method.method.seed_parameter(config)
    if fit_seed is not None:
        overrides[fit_seed[0]] = data_seed
    return overrides


def seeded_config(config: ExperimentConfig, data_seed: int, spec=None) -> ExperimentConfig:
    """``config`` as one run of its study: the data seed in the excitation, the data split,
    the surrogate (when its settings have a ``seed``) and the iterative rounds (offset from
    the config's), and the study's scenarios and windows in ``[closed_loop]``. ``spec``: the
    plant spec (for its reference initial states); built from the config if ``None``."""
    study = config.study
    data = config.to_dict()
    data.pop("study", None)
    data.pop("sweep", None)
    for dotted, value in data_seed_overrides(config, data_seed).items():
        set_dotted(data, dotted, value)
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
    return config_from_dict(data, config.base_dir, config.files)


def study_setups(config: ExperimentConfig) -> dict[tuple[str, int], Setup]:
    """Every run of the study, ``{(variant, data_seed): Setup}``, each validated (plant,
    cost, scenarios) before any data are generated."""
    config, _ = family_config(config)
    study = config.study
    if not study.data_seeds:
        raise ValueError("study.data_seeds is empty: the config has no [study]")
    folder_names(study.variants, "study.variants")  # two variants, one folder: an error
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
    metric = next(iter(setups.values())).spec.reference_metric
    if spec_refs and metric != study.metric:
        raise ValueError(f"study.metric = {study.metric!r}, but the plant spec's references "
                         f"measure {metric!r}: set [study] metric = {metric!r}")
    return setups


def _run_path(out: Path, variant: str, seed: int) -> Path:
    """Where the run of ``variant`` on ``seed`` lands in a study's folder
    ([`jaxmpc.outputs.folder_name`][jaxmpc.outputs.folder_name] of the variant; checked to lie inside ``out``)."""
    path = out / folder_names([variant], "study.variants")[variant] / f"seed_{seed}"
    check_inside(path, out, f"the run of variant {variant!r}, data seed {seed},")
    return path


def _reuse(path: Path, setup: Setup) -> RunMetrics | None:
    """The metrics of a complete earlier run at ``path`` of the same config by the same code
    ([`jaxmpc._version.code_version`][jaxmpc._version.code_version]), if any."""
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    same = (metrics.get("config") == json.loads(json.dumps(setup.config.to_dict()))
            and metrics.get("code") == code_version())
    return RunMetrics.from_json(metrics) if same else None


def _shared(table: dict) -> dict:
    """A config table as JSON gives it back, without its study's variants (what every
    variant of the study shares)."""
    shared = json.loads(json.dumps(table))
    shared.get("study", {}).pop("variants", None)
    return shared


def earlier_variants(config: ExperimentConfig, earlier: dict) -> dict[str, dict]:
    """The variants of an earlier study summary ``earlier`` (what [`summarise_study`][jaxmpc.study_report.summarise_study]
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
    config in ``out_dir`` (what [`run_study`][jaxmpc.study.run_study] would reuse). ``setups``: the study's
    [`study_setups`][jaxmpc.study.study_setups], when already made."""
    setups = study_setups(config) if setups is None else setups
    out = Path(out_dir)
    return [name for name in config.study.variants
            if all(_reuse(_run_path(out, name, seed), setups[name, seed]) is not None
                   for seed in config.study.data_seeds)]


def run_task(table: dict, base_dir: str, path: str) -> RunMetrics:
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
              setups: dict | None = None) -> StudySummary:
    """Run every ``(variant, data seed)`` of ``config.study`` (a full pipeline run each) and
    write ``study.json`` / ``study.md`` / ``study.png`` to ``out_dir``. Returns the summary
    ([`summarise_study`][jaxmpc.study_report.summarise_study]). ``resume``: reuse a complete earlier run of the same config and
    code. ``client``: a ``distributed.Client`` whose workers run the runs as tasks (a
    killed worker's task is run again elsewhere); ``None``: one after another here. The
    numbers are the same either way. ``setups``: [`study_setups`][jaxmpc.study.study_setups] of a study with these
    variants or more, when already made (each setup checks a run against its plant, which
    for an ``auto`` integrator means solving the plant)."""
    config, family = family_config(config)
    if setups is None:
        setups = study_setups(config)  # everything checked before the first run
    setups = {(name, seed): setups[name, seed] for name in config.study.variants
              for seed in config.study.data_seeds}
    out = check_output_folder(out_dir, config.input_files(), resume=True)
    with output_lock(out):
        return _run_study(config, family, setups, out, progress, resume, plots, client)


def _run_study(config, family, setups, out: Path, progress, resume, plots,
               client) -> StudySummary:
    out.mkdir(parents=True, exist_ok=True)
    runs, todo = {}, {}
    for (name, seed), setup in setups.items():
        path = _run_path(out, name, seed)
        metrics = _reuse(path, setup) if resume else None
        if metrics is None:
            todo[name, seed] = (setup, path)
        else:
            runs[name, seed] = metrics
    report = RunProgress(len(todo), config.study.metric, progress)
    if client is None:
        for (name, seed), (setup, path) in todo.items():
            if progress:
                print(f"study: {name}, data seed {seed} ...")
            runs[name, seed] = run_experiment(setup, path, progress=progress, plots=False,
                                              force=True)
            report.done(name, seed, runs[name, seed])
    elif todo:
        from distributed import as_completed

        futures = {key: client.submit(run_task, setup.config.to_dict(), setup.config.base_dir,
                                      str(path.resolve()), key=f"{path.parent.name}-seed-{key[1]}",
                                      pure=False)
                   for key, (setup, path) in todo.items()}
        if progress:
            print(f"study: {len(futures)} runs on {len(client.scheduler_info()['workers'])} "
                  f"worker(s) ({len(runs)} reused)")
        key_of = {future.key: key for key, future in futures.items()}
        for future in as_completed(list(futures.values())):  # each as it completes
            key = key_of[future.key]
            runs[key] = future.result()
            report.done(*key, runs[key])
    runs = {key: runs[key] for key in setups}  # the study's order
    summary = with_family(summarise_study(config, runs), family)
    _write_summary(out, summary)
    if plots:
        plot_study(summary, out / "study.png")
    return summary


def with_family(summary: StudySummary, family: dict | None) -> StudySummary:
    """``summary`` with its family's record and per-member results (``None``: as it is)."""
    if family is None:
        return summary
    return summary.replace(family={**family, "summary": family_summary(summary, family)})


def _write_summary(out: Path, summary: StudySummary) -> None:
    write_text_atomic(out / "study.json", json.dumps(summary.to_json(), indent=2))
    table = study_table(summary)
    if "family" in summary:
        table = family_table(summary) + "\n" + table
    write_text_atomic(out / "study.md", table)


def _same_scenarios(earlier: dict, summary: dict) -> bool:
    return (earlier.get("initial_states") == summary["initial_states"]
            and earlier.get("windows") == summary["windows"])


def study(config: ExperimentConfig, out_dir: str | Path, *, variants=None, data_seeds=None,
          keep_from: dict | None = None, yardstick_from: dict | None = None,
          yardstick_run=None, artifact: str | Path | None = None, resume: bool = True,
          plots: bool = True, progress: bool = True, workers: int | None = None,
          scheduler: str | None = None, command: str | None = None) -> StudySummary:
    """The study of ``config`` as ``jaxmpc study`` runs it; returns its summary, also
    written to ``out_dir/study.json`` (``study.md``, ``study.png``) and, with ``artifact``,
    copied there (and its figure beside it, ``.png``), with ``command`` (the command line
    that ran it) as its ``"command"``: what the docs cite beside its tables.

    * ``data_seeds``: run on these seeds instead of ``[study] data_seeds``.
    * ``variants``: run only these (names of ``[study] variants``); the summary also reports
      every other variant already complete in ``out_dir`` or in ``keep_from``.
    * ``keep_from``: an earlier summary (e.g. a committed artifact) whose variants that the
      config would run exactly ([`earlier_variants`][jaxmpc.study.earlier_variants]) are reported instead of run.
    * ``workers`` / ``scheduler``: run the runs as tasks on that many local worker processes
      or on a running Dask cluster ([`study_client`][jaxmpc.study_cluster.study_client]), started after every check.
    * ``yardstick_from``: an earlier summary whose ``perfect_model`` yardstick is reported
      when it was run on the same states and windows; ``yardstick_run(config, states)``
      computes one otherwise (``None``: no yardstick). Both add each seed's
      ``fraction_of_perfect_model``.

    Everything is checked before the first run (``ValueError`` naming the option)."""
    check_workers(workers)
    check_scheduler(scheduler)
    # Before any run is prepared (each prepare checks its plant: seconds).
    config, family = chosen_runs(config, variants, data_seeds)
    out = check_output_folder(out_dir, config.input_files(), resume=True)
    if artifact is not None:
        for written in (Path(artifact), Path(artifact).with_suffix(".png")):
            check_output_file(written, config.input_files(), "artifact")
    setups = study_setups(config)  # every run checked before the first, once
    with output_lock(out):  # a second study on this folder is refused while this runs
        return _study_in(config, family, setups, out, variants, keep_from, yardstick_from,
                         yardstick_run, artifact, resume, plots, progress, workers, scheduler,
                         command)


def _study_in(config, family, setups, out, variants, keep_from, yardstick_from,
              yardstick_run, artifact, resume, plots, progress, workers, scheduler,
              command) -> StudySummary:
    kept = earlier_variants(config, keep_from) if keep_from else {}
    if variants:
        done = set(complete_variants(config, out, setups)) | set(kept)
        config = config.with_value("study.variants", {
            name: overrides for name, overrides in config.study.variants.items()
            if name in variants or name in done})
    to_run = {name: overrides for name, overrides in config.study.variants.items()
              if name not in kept}
    if to_run:
        distributed = workers is not None or scheduler is not None
        n_runs = len(to_run) * len(config.study.data_seeds)
        client = (study_client(min(workers, n_runs) if workers else None, scheduler)
                  if distributed else None)
        try:
            summary = run_study(config.with_value("study.variants", to_run), out,
                                progress=progress, resume=resume, plots=False, client=client,
                                setups=setups)
        finally:
            if client is not None:
                client.close()
                if client.cluster is not None:  # a local cluster of this study's own
                    client.cluster.close()
    else:  # everything reported from keep_from: the summary's frame from it
        summary = StudySummary.from_json({k: v for k, v in keep_from.items()
                                          if k not in ("perfect_model", "command")})
    summary = summary.replace(
        variants={name: kept.get(name) or summary.variants[name]
                  for name in config.study.variants},
        # Each variant's folder under out_dir, beside its name (jaxmpc.outputs.folder_name).
        study={**summary.study, "variants": json.loads(json.dumps(config.study.variants)),
               "folders": folder_names(config.study.variants, "study.variants")},
        config=config.to_dict())
    earlier = (yardstick_from or {}).get("perfect_model")
    if earlier and _same_scenarios(yardstick_from, summary):
        summary = with_yardstick(summary, earlier)
    elif yardstick_run is not None:
        summary = with_yardstick(summary, yardstick_run(config, summary["initial_states"]))
    summary = with_family(summary, family)
    _write_summary(out, summary)
    if plots:
        extra = ({"perfect model": summary["perfect_model"]["average"][summary["headline"]]}
                 if "perfect_model" in summary else None)
        plot_study(summary, out / "study.png", extra_lines=extra)
    if artifact is not None:
        artifact = Path(artifact)
        recorded = summary if command is None else summary.replace(command=command)
        write_text_atomic(artifact, json.dumps(recorded.to_json(), indent=2))
        if plots:
            write_bytes_atomic(artifact.with_suffix(".png"), (out / "study.png").read_bytes())
    return summary
