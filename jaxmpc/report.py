"""The one renderer of Markdown: tables, the marked sections of a document, and the tables
of a run's records (a sweep's ``sweep.md``, a study's ``study.md``, a plant family's table).

A document's generated parts sit between two markers::

    <!-- report:NAME -->
    ...
    <!-- /report:NAME -->

[`render`][jaxmpc.report.render] replaces each with what ``sections[NAME]()`` returns, and
[`differing_sections`][jaxmpc.report.differing_sections] names those whose text differs (the docs' sections are declared
by the ``reports`` package of the checkout: ``python -m reports``). Standard library only.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping

from jaxmpc.diagnostics import window_key, window_label

__all__ = ["MARKER", "differing_sections", "distribution_table", "family_table",
           "markdown_table", "per_seed_table", "render", "source_note", "study_table",
           "sweep_table"]

MARKER = re.compile(r"(<!-- report:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /report:(?P=name) -->)",
                    re.S)


def markdown_table(columns: list[str], rows: Iterable[list[str]]) -> list[str]:
    """The lines of a Markdown table: a header of ``columns``, its separator, a line per row
    of cells (each row as long as ``columns``)."""
    return (["| " + " | ".join(columns) + " |", "|---" * len(columns) + "|"]
            + ["| " + " | ".join(cells) + " |" for cells in rows])


def source_note(*paths: str, command: str) -> str:
    """Where a table's numbers come from: its artifacts and the command that made them, as a
    paragraph of its own (after a blank line, so that it never reads as a table row)."""
    files = ", ".join(f"`{p}`" for p in paths)
    return f"\n\n(From {files}; `{command}`.)\n"


def render(text: str, sections: Mapping[str, Callable[[], str]]) -> str:
    """``text`` with every marked section replaced by what its renderer returns; a marker
    with no renderer is a ``ValueError``."""
    def replace(match):
        name = match["name"]
        if name not in sections:
            raise ValueError(f"section {name!r} has no renderer (known: {sorted(sections)})")
        return match[1] + sections[name]().rstrip("\n") + "\n" + match[4]
    return MARKER.sub(replace, text)


def differing_sections(text: str, sections: Mapping[str, Callable[[], str]]) -> list[str]:
    """The names of the marked sections of ``text`` whose body differs from the rendered one."""
    rendered = {m["name"]: m["body"] for m in MARKER.finditer(render(text, sections))}
    return [m["name"] for m in MARKER.finditer(text) if rendered[m["name"]] != m["body"]]


# ---------------------------------------------------------------------------------------------
# A study's tables (its summary: jaxmpc.study_report.summarise_study).

def _state_range(variant: dict, summary: dict) -> float:
    """How far apart a seed's initial states end: the range of the per-state headline values
    within each seed (collapsed scenarios left out: the count says those), averaged over the
    seeds."""
    ranges = []
    for seed in variant["seeds"]:
        threshold = summary["collapse_threshold"]
        kept = [v for v in seed["per_state"] if threshold is None or v >= threshold]
        ranges.append(max(kept) - min(kept) if kept else 0.0)
    return sum(ranges) / len(ranges)


def distribution_table(summary: dict) -> str:
    """Markdown: per variant, the headline over the seeds (mean with its fraction of the
    reference, worst and best seed, spread), the range over states, the worst scenario, the
    collapsed scenarios, the other windows, the cost gap and the plant samples; the
    perfect-model yardstick as a last row when the summary has one."""
    headline, metric = summary["headline"], summary["study"]["metric"]
    others = [window_key(metric, w) for w in summary["windows"]][:-1]
    name = "mean y" if metric == "mean_y" else "value"
    reference = summary["references"].get(summary["reference"])

    def of(value):
        return f" ({value / reference:.3f})" if reference else ""

    header = (["variant", f"{name} {window_label(headline)} over seeds"
               + (f" (of {reference:g})" if reference else ""), "worst seed", "best seed",
               "spread", "range over states", "worst scenario", "collapsed"]
              + [f"{name} {window_label(w)}" for w in others]
              + ["cost gap", "plant samples / seed"])
    rows = []
    for variant, v in summary["variants"].items():
        o = v["over_seeds"][headline]
        gaps = [s["mean_cost_gap"] for s in v["seeds"] if s["mean_cost_gap"] is not None]
        rows.append(
            [variant, f"**{o['mean']:.4f}**{of(o['mean'])}", f"{o['worst']:.4f}",
             f"{o['best']:.4f}", f"{o['spread']:.4f}", f"{_state_range(v, summary):.4f}",
             f"{v['worst_scenario']:.4f}{of(v['worst_scenario'])}", f"{v['n_collapsed']}"]
            + [f"{v['over_seeds'][w]['mean']:.4f}" for w in others]
            + [f"{sum(gaps) / len(gaps):+.4f}" if gaps else "", f"{v['max_plant_samples']:,}"])
    perfect = summary.get("perfect_model")
    if perfect:
        p = perfect["average"]
        rows.append(
            [f"{perfect['name']} (no data; the yardstick)", f"**{p[headline]:.4f}**"
             f"{of(p[headline])}", "", "", "", "",
             f"{min(r[headline] for r in perfect['per_state']):.4f}", ""]
            + [f"{p[w]:.4f}" for w in others] + ["", ""])
    lines = markdown_table(header, rows)
    n_seeds = len(summary["study"]["data_seeds"])
    threshold = summary["collapse_threshold"]
    return ("\n".join(lines)
            + f"\n\n{n_seeds} data seeds x {summary['n_states']} initial states per variant "
              f"({n_seeds * summary['n_states']} closed loops of "
              f"{summary['study']['t_final']:g} time units each); "
            + (f"collapsed: headline below {threshold:.4f}; " if threshold is not None else "")
            + "range over states: the highest minus the lowest state's headline within a "
              "seed (collapsed scenarios left out), averaged over the seeds; cost gap: "
              "realised minus predicted horizon cost, averaged over the scenarios' steps.")


def per_seed_table(summary: dict) -> str:
    """Markdown: per variant, each seed's mean and worst state over the headline window
    (with the collapsed scenarios and the fraction of the perfect model where known)."""
    headline = summary["headline"]
    seeds = summary["study"]["data_seeds"]
    rows = [[name, *(f"{s['mean'][headline]:.4f} / {s['worst'][headline]:.4f}"
                     + (f" ({s['n_collapsed']} coll.)" if s["n_collapsed"] else "")
                     + (f", {s['fraction_of_perfect_model']:.3f} of the perfect model"
                        if "fraction_of_perfect_model" in s else "")
                     for s in v["seeds"])]
            for name, v in summary["variants"].items()]
    return "\n".join(markdown_table(
        ["variant", *(f"seed {s}: mean / worst {window_label(headline)}" for s in seeds)], rows))


def study_table(summary: dict) -> str:
    """``study.md``: the study's name and states, [`distribution_table`][jaxmpc.report.distribution_table] and
    [`per_seed_table`][jaxmpc.report.per_seed_table]."""
    return (f"{summary['name']}: {summary['n_states']} initial states per seed, headline "
            f"{window_label(summary['headline'])}\n\n" + distribution_table(summary)
            + "\n\n" + per_seed_table(summary) + "\n")


# ---------------------------------------------------------------------------------------------
# A plant family's table (a study with [study.family]: jaxmpc.study_family).

def family_table(summary: dict) -> str:
    """Markdown: per variant, one row per member and one over the family, as fractions of
    each member's reference."""
    family = summary["family"]
    lines = [f"Family `{family['kind']}` (seed {family['seed']}, {family['n_members']} members)"
             f" x data seeds {summary['study']['data_seeds']}, {summary['n_states']} states; "
             f"fractions of each member's `{summary['reference']}` over "
             f"`{summary['headline']}`.", ""]
    for variant, result in family["summary"].items():
        over = result["over_family"]
        rows = [[member, f"{row['reference']:.4g}", f"{row['mean']:.3f}",
                 f"{row['worst_seed']:.3f}", f"{row['worst_scenario']:.3f}"]
                for member, row in result["members"].items()]
        rows.append(["**over the family**", "", f"{over['mean']:.3f} (worst member "
                     f"{over['worst_member_mean']:.3f}, {over['worst_member']})",
                     f"{over['worst_run']:.3f}", f"{over['worst_scenario']:.3f}"])
        lines += [f"**{variant}**", "", *markdown_table(
            ["member", "reference", "mean over seeds", "worst seed", "worst scenario"], rows),
                  "",
                  f"Members at >= 0.98: {over['members_at_least_0.98']} of "
                  f"{over['n_members']}; runs below 0.95: {over['runs_below_0.95']}.", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# A sweep's table (``sweep.md``).

def sweep_table(parameter: str, values: list, results: list[dict]) -> str:
    """Markdown: a row per value of the swept ``parameter``, each run's average and worst
    over every report window and its closed-loop time (``results``: the runs' metrics)."""
    keys = list(results[0]["average"])
    rows = [[str(v), *(f"{m['average'][k]:.4f} / {m['worst'][k]:.4f}" for k in keys),
             f"{m['timing']['closed_loop_s']:.2f}"] for v, m in zip(values, results)]
    return "\n".join(markdown_table([parameter, *(f"{k} (avg / worst)" for k in keys),
                                     "closed loop (s)"], rows)) + "\n"
