"""Where the time goes (docs/benchmarks.md, benchmarks/results.md): the side by side with the
paper's stack, the profile, scale, latency, the defaults, a data seed, a study's workers and
the forest's walk, each from its own artifact under benchmarks/."""

from __future__ import annotations

from reports.artifacts import load, measured, note, reproduce


def _num(value: float) -> str:
    """Three significant digits, thousands separated: 0.317, 1.41, 862, 7,201."""
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"


def _median(values) -> float:
    """The median (of an even count, the mean of the two middle values)."""
    values = sorted(values)
    return values[len(values) // 2] if len(values) % 2 else 0.5 * (
        values[len(values) // 2 - 1] + values[len(values) // 2])


def _median_range(values, scale=1.0) -> str:
    values = sorted(v * scale for v in values)
    return f"{_num(_median(values))} ({_num(values[0])}–{_num(values[-1])})"


def speed_baseline() -> str:
    base = load("benchmarks/baseline.json")
    lines = ["| setting | surrogate (both stacks) | stack | ms / decision, wall: median "
             "(range) | ms / decision, process CPU | evals / decision | us / evaluation "
             "(wall) | 9 x 400 decisions (s, from the median) | speed-up (medians) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in base["rows"]:
        for stack in ("baseline", "jaxmpc"):
            r = row[stack]
            speed = f"**{row['speedup_wall']:,.0f}x**" if stack == "jaxmpc" else ""
            lines.append(
                f"| {row['setting']} | {row['surrogate']} | {r['label']} | "
                f"{_median_range(r['wall_s_per_decision'], 1e3)} | "
                f"{_median_range(r['cpu_s_per_decision'], 1e3)} | "
                f"{r['evals_per_decision']:.0f} | "
                f"{_median_range(r['wall_s_per_decision'], 1e6 / r['evals_per_decision'])} | "
                f"{r['study_s_median']:,.1f} | {speed} |")
    return ("\n".join(lines)
            + f"\n\n{base['machine']}; {base['rounds']} alternated rounds; "
              f"load average {base['load_start'][0]:.2f} at the start, "
              f"{base['load_end'][0]:.2f} at the end."
            + note("benchmarks/baseline.json"))


PROFILE_PARTS = ("surrogate evaluations", "plant", "search bookkeeping", "features",
                 "diagnostics", "host transfers", "loop machinery")


def speed_profile() -> str:
    bench = load("benchmarks/profile.json")
    names = {"kvaerno5": "before (Kvaerno5)", "auto": "after (`auto`: Tsit5)"}
    lines = ["| path | variant | total (s) | " + " | ".join(PROFILE_PARTS) + " |",
             "|---|---|---|" + "---|" * len(PROFILE_PARTS)]
    for r in bench["rows"]:
        parts = " | ".join(f"{r['parts_s'][p]:.2f} ({100 * r['parts_share'][p]:.0f} %)"
                           for p in PROFILE_PARTS)
        lines.append(f"| {r['path']} ({r['config']}) | {names.get(r['variant_name'], r['variant_name'])}"
                     f" | {r['total_s']:.2f} | {parts} |")
    first = bench["rows"][0]
    return "\n".join(lines) + (
        f"\n\n{first['states']} states x {first['samples']} samples ({first['decisions_per_state']}"
        f" decisions each), one JAX device; seconds (share of the total). "
        + measured(bench, "benchmarks/profile.json"))


def speed_scale() -> str:
    bench = load("benchmarks/scale.json")
    lines = ["| path | states | before: Kvaerno5, 1 device, old walk (s) | after, old walk (s) "
             "| after: `auto`, one device per core, new walk (s) | speed-up | of it, the walk "
             "| compile, after (s) | mean y [6, 10], before / after | "
             "largest change of a state's mean y |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        after, before = r["cases"]["after"], r["cases"].get("before")
        old_walk = r["cases"].get("old walk")
        cells = [f"{r['path']} ({r['config']})", f"{r['states']:,}",
                 f"{before['run_s']:.1f}" if before else "(not run)",
                 (f"{old_walk['run_s']:.1f}" + ("" if r["walk_same_y"] else " (other y!)"))
                 if old_walk else "",
                 f"{after['run_s']:.1f} ({after['devices']} devices, {after['integrator']})",
                 f"{r['speedup']:.2f}x" if before else "",
                 f"{r['walk_speedup']:.2f}x" if old_walk else "", f"{after['compile_s']:.1f}",
                 (f"{r['mean_y_late']['before']:.4f} / {r['mean_y_late']['after']:.4f}"
                  if before else ""),
                 f"{r['max_abs_change_mean_y_late']:.1e}" if before else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + (
        f"\n\n500 samples per state, chunks of {bench['rows'][0]['chunk']} scenarios, the same "
        f"fitted controller, states, warm-ups and keys in every column; the walk matters on "
        f"the forest path only (its old-walk case has the after plant and devices). "
        + measured(bench, "benchmarks/scale.json"))


def speed_latency() -> str:
    bench = load("benchmarks/latency.json")
    lines = ["| mode | pinned | p50 (ms) | p95 (ms) | p99 (ms) | decisions |",
             "|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        lines.append(f"| {r['mode']} | {r['pinned']} | {r['p50_ms']:.3f} | {r['p95_ms']:.3f} | "
                     f"{r['p99_ms']:.3f} | {r['n']:,} |")
    return "\n".join(lines) + (
        f"\n\nSetting {bench['setting']}, {bench['evals_per_decision']} evaluations per "
        f"decision; one `LiveController` call per decision on windows of the learning record; "
        f"the modes alternate in {bench['rounds']} rounds. "
        + measured(bench, "benchmarks/latency.json"))


def speed_defaults() -> str:
    bench = load("benchmarks/defaults.json")
    lines = ["| defaults | closed loop (s), each round | compile (s) | whole `jaxmpc run` (s) | "
             "average mean y [6, 10] | rounds reproduce |", "|---|---|---|---|---|---|"]
    labels = {"old": "old: one JAX device, one program over the batch",
              "new": "new: one device per core, waves of one shape"}
    for side in ("old", "new"):
        r = bench[side]
        lines.append(f"| {labels[side]} | {', '.join(f'{v:.1f}' for v in r['closed_loop_s'])} | "
                     f"{', '.join(f'{v:.1f}' for v in r['compile_s'])} | "
                     f"{', '.join(f'{v:.0f}' for v in r['process_s'])} | "
                     f"{r['average_mean_y_6_10']:.5f} | {'yes' if r['rounds_reproduce'] else 'no'} |")
    return "\n".join(lines) + (
        f"\n\n`mlp_dof2` as shipped with {bench['states']:,} random initial states, each run "
        f"a fresh process, old and new alternated in {bench['rounds']} rounds: the closed loop "
        f"is {bench['speedup_closed_loop_median']:.2f}x faster (medians). The old and new "
        f"runs differ in {bench['states_changed']:,} of the states, by at most "
        f"{bench['largest_change_of_a_state_mean_y_6_10']:.3f} in a state's mean y. "
        + measured(bench, "benchmarks/defaults.json"))


#: A data seed's phases as its benchmarks record them, in the order they run.
SEED_PHASES = ["excitation_s", "first_fit_s", "refits_s", "check_runs_s",
               "final_closed_loop_s", "whole_process_s"]


def _phase_header(first: str, extra: tuple[str, ...] = ()) -> list[str]:
    """A table of a seed's phases: ``first`` column, one per phase (seconds), ``extra``."""
    columns = [first, *(n.removesuffix("_s").replace("_", " ") + " (s)" for n in SEED_PHASES),
               *extra]
    return ["| " + " | ".join(columns) + " |", "|---" * len(columns) + "|"]


def speed_seed() -> str:
    bench = load("benchmarks/seed.json")
    names = SEED_PHASES
    lines = _phase_header("side", ("programs compiled (of them read from the cache)",
                                   "seed's mean y [10, 30]"))
    changes = ", ".join(f"`{k} = {v}`" for k, v in bench["after_changes"].items())
    labels = {side: f"{side}: the code and `{bench['config']}` of "
                    f"`{bench.get(side + '_commit', 'unknown')[:8]}`"
              for side in ("before", "after")}
    if changes:
        labels["after"] += ", " + changes
    rounds = len(bench["before"]["phases"])

    def cell(phases, name):  # the median over the rounds, with the range when several
        values = [p[name] for p in phases]
        return f"{values[0]:.0f}" if len(values) == 1 else _median_range(values)

    def programs(runs):  # compile requests of the process, and how many the cache served
        compiled = [r["compiled"] for r in runs]
        hits = [r["cache_hits"] for r in runs]
        return f"{_median(compiled):.0f} ({_median(hits):.0f})"

    for side in ("before", "after"):
        # Round 0 ran on an empty compilation cache (cold), the later rounds on a warm one.
        phases, counts = bench[side]["phases"], bench[side]["programs"]
        for label, part in (("cold", slice(0, 1)), ("warm", slice(1, None))):
            if phases[part]:
                lines.append(f"| {labels[side]}, {label} | "
                             + " | ".join(cell(phases[part], n) for n in names)
                             + f" | {programs(counts[part])}"
                             + f" | {bench[side]['figures']['mean']:.4f} |")
    warm = {side: _median(bench[side]["warm_s"]) for side in ("before", "after")}
    return "\n".join(lines) + (
        f"\n\nOne data seed ({bench['seed']}) of `{bench['config']}`: 29 states x 30 time "
        f"units, 7 guarded rounds; each side a fresh process, alternated, {rounds} rounds: "
        f"the first on an empty compilation cache of its own (cold), the later ones on the "
        f"cache it left (warm, as every seed of a study after the first; medians, ranges in "
        f"brackets; the figures are the same in every round). Warm, "
        f"{warm['before'] / warm['after']:.2f}x faster ({warm['before']:.0f} s -> "
        f"{warm['after']:.0f} s); cold, {bench['before']['cold_s']:.0f} s -> "
        f"{bench['after']['cold_s']:.0f} s. The largest change of a state's long-run mean y "
        f"is {bench['largest_change_of_a_state']:.4f}, the seed's mean moves by "
        f"{bench['change_of_the_seed_mean']:+.4f}. "
        + measured(bench, "benchmarks/seed.json"))


def speed_epoch() -> str:
    bench = load("benchmarks/epoch.json")
    lines = ["| side | one epoch (s), median (range) | GFLOP/s per device | final validation "
             "loss |", "|---|---|---|---|"]
    for side in ("before", "after"):
        lines.append(f"| {side}: `{bench[side + '_commit'][:8]}` | "
                     f"{_median_range(bench['seconds_per_epoch'][side])} | "
                     f"{bench['gflops_per_s_per_device'][side]:.1f} | "
                     f"{bench['final_validation_loss'][side]:.3g} |")
    settings = bench["settings"]
    return "\n".join(lines) + (
        f"\n\nOne fit of {settings['n_members']} members of "
        f"{' x '.join(map(str, settings['widths']))} on {bench['training_rows']:,} training rows "
        f"({bench['steps_per_epoch']} steps of {settings['batch_size']} rows an epoch) on "
        f"{bench['devices']} CPU device(s), {bench['epochs']} epochs a fit after one fit that "
        f"compiles; each side a fresh process, alternated. The arithmetic counts the layers' "
        f"multiply-adds of the forward and backward passes "
        f"({bench['flops_per_epoch'] / 1e9:.1f} GFLOP an epoch); "
        f"{bench['median_s_per_epoch']['before'] / bench['median_s_per_epoch']['after']:.2f}x "
        f"faster an epoch. " + measured(bench, "benchmarks/epoch.json"))


def speed_deepc() -> str:
    bench = load("benchmarks/deepc_decision.json")
    lines = ["| side, QP solver | ms / decision, median (range) |", "|---|---|"]
    for side in ("before", "after"):
        lines.append(f"| {side}: `{bench[side + '_commit'][:8]}`, {bench['solvers'][side]} | "
                     f"{_num(bench['median_ms'][side])} ({_num(bench['min_ms'][side])}–"
                     f"{_num(bench['max_ms'][side])}) |")
    return "\n".join(lines) + (
        f"\n\nThe CSTR's DeePC ({bench['variant']}, every column of a "
        f"{bench['record_samples']:,}-sample record, the condensed QP), "
        f"{bench['decisions_per_round']} decisions from windows of the record a side and a "
        f"round, {bench['rounds']} rounds, each side a fresh process, alternated; "
        f"{bench['median_ms']['before'] / bench['median_ms']['after']:.1f}x faster a decision, "
        + ("the two sides decide the same plans to the last bit. "
           if bench["max_plan_difference"] == 0 else
           f"the plans of the two sides differ by at most {bench['max_plan_difference']:.1g}. ")
        + measured(bench, "benchmarks/deepc_decision.json"))


def speed_study_workers() -> str:
    bench = load("benchmarks/study_workers.json")
    lines = ["| workers | study wall time (s) | per run (s) |", "|---|---|---|"]
    for workers, wall in bench["wall_s"].items():
        lines.append(f"| {workers} | {wall:.0f} | {bench['seconds_per_run'][workers]:.0f} |")
    against = bench.get("against_before")
    text = (f"\n\nA {len(bench['seeds'])}-seed study of `{bench['config']}` (data seeds "
            f"{bench['seeds']}, {bench['runs']} runs) on local Dask worker processes, from an "
            f"empty folder each time. The per-seed figures are "
            f"{'bit for bit equal' if bench['bit_for_bit_equal'] else 'NOT equal'} between "
            f"the worker counts.")
    if against:
        over = against["over_seeds"]
        text += (f" Against the same seeds of `{bench['before_artifact']}` (the setting "
                 f"before): mean over the seeds {over['before_mean']:.4f} -> "
                 f"{over['after_mean']:.4f}, worst seed {over['before_worst_seed']:.4f} -> "
                 f"{over['after_worst_seed']:.4f}; the largest change of one seed's mean is "
                 f"{over['largest_seed_mean_change']:.4f}.")
    return "\n".join(lines) + text + " " + measured(bench, "benchmarks/study_workers.json")


def speed_walk() -> str:
    bench = load("benchmarks/walk.json")
    lines = ["| forest walk | one decision (ms), median [range] | batched, per row (us) | "
             "ns per node visit | levels walked per row | closed loop, "
             f"{bench['closed_loop_states']} states x 500 samples (s) | same leaves |",
             "|---|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        d, b, c = r["decision_ms"], r["batch_per_row_us"], r["closed_loop_s"]
        lines.append(f"| {r['walk']} | {d['median']:.3f} [{d['min']:.3f}, {d['max']:.3f}] | "
                     f"{b['median']:.2f} | {r['ns_per_node_visit']:.2f} | "
                     f"{r['levels_walked_per_row']} | {c['median']:.2f} [{c['min']:.2f}, "
                     f"{c['max']:.2f}] | {'yes' if r['same_as_node_indexed'] else 'no'} |")
    return "\n".join(lines) + (
        f"\n\nSetting {bench['setting']}; {bench['decisions']} decisions and a batch of "
        f"{bench['batch_rows']} decision rows per walk and round, the walks alternated in "
        f"{bench['rounds']} rounds, the process pinned to core {bench['pinned_core']}; a row's "
        f"own path is {bench['mean_path_levels']:.1f} levels on average. "
        + measured(bench, "benchmarks/walk.json"))




def speed_cli_startup(path: str = "benchmarks/cli_startup.json") -> str:
    """What the command line costs before it answers, before and after a change (its lazy
    imports: ``benchmarks/cli_startup.json``)."""
    bench = load(path)
    median, ranges = bench["median_s"], bench["range_s"]
    lines = ["| command | before: s, median (range) | after: s, median (range) |", "|---|---|---|"]
    for command in median["before"]:
        cells = [f"{_num(median[side][command])} ({_num(ranges[side][command][0])}–"
                 f"{_num(ranges[side][command][1])})" for side in ("before", "after")]
        lines.append(f"| `jaxmpc {command}` | {cells[0]} | {cells[1]} |")
    rounds = len(bench["seconds"]["before"]["--version"])
    return "\n".join(lines) + (
        f"\n\nEach a fresh process, before and after alternated, {rounds} rounds. "
        + measured(bench, path))


def _before_after_calls(bench: dict, what: str) -> list[str]:
    """A before-and-after table of a benchmark's timed calls (``median_s`` / ``range_s`` by
    side and call), with the speed-up of the medians."""
    median, ranges = bench["median_s"], bench["range_s"]
    lines = [f"| {what} | before: s, median (range) | after: s, median (range) | speed-up "
             "(medians) |", "|---|---|---|---|"]
    for call in median["before"]:
        cells = [f"{_num(median[side][call])} ({_num(ranges[side][call][0])}–"
                 f"{_num(ranges[side][call][1])})" for side in ("before", "after")]
        lines.append(f"| {call} | {cells[0]} | {cells[1]} | "
                     f"{median['before'][call] / median['after'][call]:.1f}x |")
    return lines


def speed_mlp_cold_fit() -> str:
    """A process's first MLP fit, before and after the initial weights became one program."""
    bench = load("benchmarks/mlp_cold_fit.json")
    rounds = len(bench["seconds"]["before"]["first fit"])
    return "\n".join(_before_after_calls(bench, "fit")) + (
        f"\n\nA 2-member MLP (one hidden layer of 8) fitted for 3 epochs on 400 rows, twice in "
        f"a fresh process without a compilation cache (the first fit compiles), before and "
        f"after alternated, {rounds} rounds; both sides fit the same weights to the last bit. "
        + measured(bench, "benchmarks/mlp_cold_fit.json"))


def speed_rk4_check() -> str:
    """The RK4 plant's stability check, before and after its accurate step left diffrax."""
    bench = load("benchmarks/rk4_check.json")
    lines = _before_after_calls(bench, "call")
    rounds = len(bench["seconds"]["before"]["first call"])
    return "\n".join(lines) + (
        f"\n\n`check_rk4_stability` of the paper's RK4 CSTR from its {bench['states']} "
        f"reference states, twice in a fresh process without a compilation cache (the first "
        f"call compiles), before and after alternated, {rounds} rounds; both sides flag the "
        f"same states ({', '.join(map(str, bench['flagged']))}). "
        + measured(bench, "benchmarks/rk4_check.json"))


def speed_suite_compilation() -> str:
    """The README's test command as it compiles by default, against the same tests compiled
    another way (benchmarks/suite_compilation.py names the sides)."""
    bench = load("benchmarks/suite_compilation.json")
    rows = ["| tests compiled | environment | wall s, median (range) | runs |", "|---|---|---|---|"]
    for side, runs in bench["runs"].items():
        low, high = bench["range_wall_s"][side]
        environment = ", ".join(f"`{k}={v}`" for k, v in bench["environments"][side].items())
        rows.append(f"| {side} | {environment or 'as the README runs it'} | "
                    f"{bench['median_wall_s'][side]:.0f} ({low:.0f}–{high:.0f}) | {len(runs)} |")
    default = bench["median_wall_s"]["default"]
    ratios = "; ".join(f"{median / default:.2f}x as fast as \"{side}\""
                       for side, median in bench["median_wall_s"].items() if side != "default")
    return "\n".join(rows) + (
        f"\n\n`python -m pytest -q` (the same {bench['tests']} tests on every side, passed or, "
        f"where a side keeps the fusion emitters, the check of the older emitters skipped) "
        f"in one clone of "
        f"{bench['commit'][:7]}, each run a fresh process with an empty compilation cache, the "
        f"sides alternated; only the environment differs. The default is {ratios}, on the "
        f"medians. " + measured(bench, "benchmarks/suite_compilation.json"))


def speed_compile_cache() -> str:
    """One data seed with the persistent compilation cache off, cold (empty) and warm."""
    bench = load("benchmarks/compile_cache.json")
    names = SEED_PHASES
    lines = _phase_header("cache")
    for mode in ("off", "cold", "warm"):
        phases = bench["phases"][mode]
        lines.append(f"| {mode} | " + " | ".join(
            _median_range([p[n] for p in phases]) if len(phases) > 1 else f"{phases[0][n]:.0f}"
            for n in names) + " |")
    return "\n".join(lines) + (
        f"\n\nOne data seed ({bench['seed']}) of `{bench['config']}`, each mode a fresh process; "
        f"{bench['cache_entries_per_round'][0]} programs written to the cache; the largest "
        f"change of a state's long-run mean between the modes is "
        f"{bench['largest_change_of_a_state']:.4f}. " + measured(bench, "benchmarks/compile_cache.json"))


def speed_waves() -> str:
    """1,000 closed loops all at once and in chunks of 100, before and after the bounded
    CPU wave (``benchmarks/waves.json``)."""
    bench = load("benchmarks/waves.json")
    lines = ["| path | chunk_size | before: run (s), median (range) | after: run (s), median "
             "(range) | speed-up (medians) | mean y [6, 10], before / after |",
             "|---|---|---|---|---|---|"]
    notes = []
    for path, row in bench["paths"].items():
        for chunk in (0, 100):
            before, after = (row["run_s"][f"{side}, chunk {chunk}"] for side in ("before", "after"))
            ratio = _median(before) / _median(after)  # the medians the table shows
            means = [row["mean_y_6_10"][f"{side}, chunk {chunk}"] for side in ("before", "after")]
            lines.append(f"| {path} ({row['config']}) | {chunk or 'all at once'} | "
                         f"{_median_range(before)} | {_median_range(after)} | {ratio:.2f}x | "
                         f"{means[0]:.4f} / {means[1]:.4f} |")
        notes.append(f"{path}: the after side's chunked decisions "
                     f"{'equal' if row['after_chunked_equals_whole'] else 'differ from'} its "
                     f"unchunked ones; the largest change of a state's mean y from before to "
                     f"after is {row['largest_change_of_a_state']:.1e}")
    return "\n".join(lines) + (
        f"\n\n{bench['states']:,} initial states x 500 samples of one fitted controller per "
        f"path, each case a fresh process, before and after alternated, {bench['rounds']} "
        f"rounds (median, range); {'; '.join(notes)}. "
        + measured(bench, "benchmarks/waves.json"))


SECTIONS = {
    "speed-baseline": speed_baseline,
    "speed-profile": speed_profile,
    "speed-scale": speed_scale,
    "speed-latency": speed_latency,
    "speed-defaults": speed_defaults,
    "speed-seed": speed_seed,
    "speed-epoch": speed_epoch,
    "speed-study-workers": speed_study_workers,
    "speed-walk": speed_walk,
    "speed-cli-startup": speed_cli_startup,
    "speed-cli-config-error": lambda: speed_cli_startup("benchmarks/cli_config_error.json"),
    "speed-cli-config-lazy": lambda: speed_cli_startup("benchmarks/cli_config_lazy.json"),
    "speed-rk4-check": speed_rk4_check,
    "speed-suite-compilation": speed_suite_compilation,
    "speed-mlp-cold-fit": speed_mlp_cold_fit,
    "speed-compile-cache": speed_compile_cache,
    "speed-waves": speed_waves,
    "speed-deepc": speed_deepc,
    "reproduce-benchmarks": lambda: reproduce(*(f"benchmarks/{name}.json" for name in (
        "baseline", "profile", "defaults", "seed", "epoch", "compile_cache", "waves",
        "study_workers", "scale", "latency", "cli_startup", "cli_config_error",
        "cli_config_lazy", "rk4_check",
        "mlp_cold_fit", "suite_compilation", "deepc_decision", "results"))),
}
