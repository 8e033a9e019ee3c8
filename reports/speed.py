"""The suite's speed tables (``python -m benchmarks`` writes ``benchmarks/results.json``): one
cost evaluation, one decision, the batched closed loop, and its scaling with the states and
the horizon; the whole of them in ``benchmarks/results.md``, parts of them in the docs."""

from __future__ import annotations

from jaxmpc.report import markdown_table
from reports.artifacts import load


def _results_tables(*sections: str, command: str) -> str:
    bench = load("benchmarks/results.json")
    lines = [line for section in sections for line in TABLES[section][1](bench)]
    return "\n".join(lines).rstrip() + (f"\n\n({bench['machine']}; "
                                         f"`benchmarks/results.json`, `{command}`.)\n")


def speed_closed_loop_scaling() -> str:
    return _results_tables("states", command="python -m benchmarks")


def speed_horizon() -> str:
    return _results_tables("horizon", command="python -m benchmarks --only horizon")


def speed_evaluation() -> str:
    return _results_tables("evaluation", "decision",
                           command="python -m benchmarks --only evaluation decision")


def walk_sentence(evaluation: list[dict]) -> list[str]:
    """The forest row's walk statistics as a sentence (none in results that predate them)."""
    walk = next((r for r in evaluation if "levels_walked" in r), None)
    if walk is None:
        return []
    share = walk["mean_path_levels"] / walk["levels_walked"]
    return [f"The JAX forest walks {walk['trees']} trees x {walk['levels_walked']} levels in "
            f"lock-step ({walk['ns_per_node_visit']:.2f} ns per node visit, batched); a row's "
            f"own path is {walk['mean_path_levels']:.1f} levels on average, {share:.0%} of the "
            "lock-step work.", ""]


def _table(columns: list[str], rows: list[dict], cells) -> list[str]:
    """A Markdown table of ``columns``, a row per entry of ``rows`` (``cells(row)``)."""
    return markdown_table(columns, (cells(r) for r in rows)) + [""]


def evaluation_table(results: dict) -> list[str]:
    table = _table(["model", "one row, jit (us)", "batched, per row (us)"],
                   results["evaluation"],
                   lambda r: [r["model"], f"{r['one_row_us']:.1f}",
                              f"{r['batched_per_row_us']:.2f}"])
    return table + walk_sentence(results["evaluation"])


def decision_table(results: dict) -> list[str]:
    return ["Two threads (the default process) and pinned to one core (a subprocess, "
            "`benchmarks/latency.py`; XLA then runs the decision on one thread).", ""] + _table(
        ["setting", "paper's stack (ms)", "jaxmpc forest (ms)", "jaxmpc MLP (ms)",
         "forest, 1 core (ms)", "MLP, 1 core (ms)", "forest speed-up (1 core)"],
        results["decision"],
        lambda r: [r["setting"], f"{r['paper_stack_ms']:.0f}", f"{r['forest_ms']:.2f}",
                   f"{r['mlp_ms']:.2f}", f"{r['forest_1core_ms']:.2f}",
                   f"{r['mlp_1core_ms']:.2f}",
                   f"{r['speedup_forest']:.0f}x ({r['speedup_forest_1core']:.0f}x)"])


def closed_loop_table(results: dict) -> list[str]:
    return _table(
        ["setting", "surrogate", "compile (s)", "run (s)", "state-steps / s",
         "evals / decision", "XLA memory (MB)", "paper's stack (s, extrapolated)", "speed-up"],
        results["closed_loop"],
        lambda r: [r["setting"], r["surrogate"], f"{r['compile_s']:.1f}", f"{r['run_s']:.2f}",
                   f"{r['state_steps_per_s']:.0f}", f"{r['evals_per_decision']:.0f}",
                   f"{r['xla_memory_mb']:.1f}", f"{r['paper_stack_s']:.0f}",
                   f"**{r['speedup']:.0f}x**"])


def states_table(results: dict) -> list[str]:
    return _table(
        ["surrogate", "states", "per chunk", "samples", "compile (s)", "run (s)",
         "ms / controlled step", "state-steps / s", "XLA memory per chunk (MB)"],
        results["states"],
        lambda r: [r["surrogate"], f"{r['states']:,}", str(r["chunk"]), str(r["samples"]),
                   f"{r['compile_s']:.1f}", f"{r['run_s']:.1f}",
                   f"{r['ms_per_controlled_step']:.1f}", f"{r['state_steps_per_s']:,.0f}",
                   f"{r['xla_memory_mb']:.1f}"])


def horizon_table(results: dict) -> list[str]:
    return _table(
        ["N", "forest depth", "samples", "run (s)", "ms / controlled step", "state-steps / s"],
        results["horizon"],
        lambda r: [str(r["horizon"]), str(r["forest_depth"]), str(r["samples"]),
                   f"{r['run_s']:.2f}", f"{r['ms_per_controlled_step']:.1f}",
                   f"{r['state_steps_per_s']:.0f}"])


#: ``results.json``'s sections: each one's title and table.
TABLES = {
    "evaluation": ("One cost evaluation", evaluation_table),
    "decision": ("One MPC decision, one state", decision_table),
    "closed_loop": ("Batched closed loop, 9 states x 500 samples (400 controlled)",
                    closed_loop_table),
    "states": ("Scaling with the number of initial states (setting A)", states_table),
    "horizon": ("Scaling with the horizon N (setting A, forest, 9 states)", horizon_table),
}


def suite_results(results: dict | None = None) -> str:
    """The suite's tables of ``results.json`` (``benchmarks/results.md``)."""
    results = load("benchmarks/results.json") if results is None else results
    lines = [f"Machine: {results['machine']}. Every number from one run of "
             f"`python -m benchmarks` ({results['date']}); wall times, medians where repeated.", ""]
    for section, (title, table) in TABLES.items():
        if section in results:
            lines += [f"### {title}", "", *table(results)]
    lines.append("Peak host memory (ru_maxrss) after each section (MB): "
                 + ", ".join(f"{k} {v:.0f}" for k, v in results["peak_rss_mb"].items()))
    return "\n".join(lines) + "\n"


SECTIONS = {
    "speed-scaling": speed_closed_loop_scaling,
    "speed-horizon": speed_horizon,
    "speed-evaluation": speed_evaluation,
    "suite-results": suite_results,
}
