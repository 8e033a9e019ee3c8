"""The beyond-steady investigation on the CSTR: each study's distribution and per-seed
tables, the settings pooled over studies on disjoint data seeds, the targets by seed set,
and the lineage of its override files."""

from __future__ import annotations

import json

import numpy as np

from jaxmpc.diagnostics import window_label
from jaxmpc.report import distribution_table, per_seed_table
from reports.artifacts import ROOT, load, note

#: The beyond-steady investigation's study artifacts. Each records the command that reproduces
#: it: the study's override file (studies/beyond_steady/, exactly the config the artifact
#: recorded; a test checks it), with the earlier artifacts it reused (--keep-from: variants;
#: --reference-from: the perfect-model yardstick, which examples/beyond_steady.py otherwise
#: computes).
BEYOND_STEADY_STUDY = "docs/results/beyond_steady_study.json"


ROBUST_STUDY = "docs/results/beyond_steady_robust_study.json"


WARM_START_STUDY = "docs/results/beyond_steady_warm_start_study.json"


ALIGNED_STUDY = "docs/results/beyond_steady_aligned_study.json"


CONFIRM_STUDY = "docs/results/beyond_steady_confirm_study.json"


FROM_CHECKS_STUDY = "docs/results/beyond_steady_learn_from_checks_study.json"


FRESH_STUDY = "docs/results/beyond_steady_learn_from_checks_15_19_study.json"


# The same settings under another name in one of the studies.
SAME_SETTING = {"robust, fresh seeds": "robust",
                "learn from checks": "aligned + 7 rounds from the check runs"}


TARGET = 0.093  # the per-seed target for the long-run mean


FLOOR = 0.95  # the floor for every scenario, as a fraction of the steady optimum


MAX_SAMPLES = 100_000  # the budget of plant samples per seed


MARGIN_STUDY = "docs/results/beyond_steady_switch_margin_study.json"


#: The shipped setting re-measured under config format 2 (the time-block split).
TIME_BLOCKS_STUDY = "docs/results/beyond_steady_time_blocks_study.json"


#: The third plant's shipped config over its study's data seeds and states.
VAN_DE_VUSSE_STUDY = "docs/results/van_de_vusse_study.json"


#: The shipped setting since the faster seed (Tsit5, 20-epoch refits, members side by side).
FAST_SEED_STUDY = "docs/results/beyond_steady_fast_seed_study.json"
#: The shipped setting on data seeds 22-29, never run before (issue 39's re-judging).
REJUDGE_STUDY = "docs/results/beyond_steady_rejudge_study.json"
#: The shipped setting on its lineage's choosing seeds 14-19, not run with it before.
REJUDGE_CHOOSING_STUDY = "docs/results/beyond_steady_rejudge_14_19_study.json"
DEPLOY_CONFIRM_STUDY = "docs/results/beyond_steady_deploy_confirm_study.json"
#: The shipped setting over data seeds 5-29 on one version of the code: seeds 5-21 and 27-29
#: here, 22-26 in the paired study of issue 39 (same code, same states).
REJUDGE_5_29_STUDY = "docs/results/beyond_steady_rejudge_5_29_study.json"
DEPLOY_22_26_STUDY = "docs/results/beyond_steady_deploy_22_26_study.json"
#: Issue 39, item 3: 2 of the 6 check runs of every round start up ([iterate.check]
#: startup_states), on the choosing seeds 5-9 beside the shipped setting.
STARTUP_CHECKS_STUDY = "docs/results/beyond_steady_startup_checks_study.json"
STARTUP_CHECKS = "4 + 2 start-up check runs"
STARTUP_CONFIRM_STUDY = "docs/results/beyond_steady_startup_checks_confirm_study.json"
#: Issue 39, item 2 on the headline setting: early stopping on a time block, seeds 5-9.
EARLY_STOPPING_STUDY = "docs/results/beyond_steady_early_stopping_by_time_study.json"
#: Issue 39, item 3: the same 4 + 2 check runs, the start-ups judged apart
#: ([iterate.check] judge_startups_apart), on seeds 5-9 beside the two above, and confirmed
#: on seeds 10-29.
STARTUPS_APART_STUDY = "docs/results/beyond_steady_startups_apart_study.json"
STARTUPS_APART = "4 + 2 start-up check runs, judged apart"
STARTUPS_APART_CONFIRM_STUDY = "docs/results/beyond_steady_startups_apart_confirm_study.json"
#: All 6 of the regime's check runs and 2 start-ups, judged apart, 15 time units each.
STARTUPS_SHORT_STUDY = "docs/results/beyond_steady_startups_short_checks_study.json"
STARTUPS_SHORT = "6 + 2 start-up check runs of 15 time units, judged apart"
#: Two first fits judged by the check runs, 6 rounds (the same 98,000 samples).
TWO_CANDIDATES_STUDY = "docs/results/beyond_steady_two_candidates_study.json"
TWO_CANDIDATES = "2 first fits, 6 rounds"
#: Fewer excitation samples and more rounds at the same 98,000 plant samples, seeds 5-9,
#: and the chosen variant's confirmation on seeds 10-29.
ROUNDS_FOR_EXCITATION_STUDY = "docs/results/beyond_steady_rounds_for_excitation_study.json"
ROUNDS_FOR_EXCITATION = "44,000 excitation samples, 8 rounds"
ROUNDS_FOR_EXCITATION_CONFIRM_STUDY = (
    "docs/results/beyond_steady_rounds_for_excitation_confirm_study.json")
#: Its runs over data seeds 5-29: (artifact, variant) pairs on disjoint seeds.
ROUNDS_FOR_EXCITATION_5_29 = ((ROUNDS_FOR_EXCITATION_STUDY, ROUNDS_FOR_EXCITATION),
                              (ROUNDS_FOR_EXCITATION_CONFIRM_STUDY, ROUNDS_FOR_EXCITATION))
#: An ensemble of 8 MLP members instead of 4, seeds 5-9.
EIGHT_MEMBERS_STUDY = "docs/results/beyond_steady_eight_members_study.json"
#: The two together: 44,000 excitation samples, 8 rounds and 8 members, seeds 5-9.
ROUNDS_AND_MEMBERS_STUDY = "docs/results/beyond_steady_rounds_and_members_study.json"
ROUNDS_AND_MEMBERS = "44,000 excitation samples, 8 rounds, 8 members"
#: The shipped setting over data seeds 5-29 on one version of the code: (artifact, variant)
#: pairs on disjoint seeds, pooled by the front page's row.
SHIPPED_5_29 = ((REJUDGE_5_29_STUDY, "as shipped"), (DEPLOY_22_26_STUDY, "as shipped"))


def study_distribution(path=BEYOND_STEADY_STUDY) -> str:
    return distribution_table(load(path)) + note(path)


def comparable(studies: list, caller: str) -> tuple[str, float]:
    """The headline and steady optimum of studies run on the same states with the same
    headline (what pooling their seeds needs); a ``ValueError`` naming ``caller`` if not."""
    first = studies[0]
    if any(s["initial_states"] != first["initial_states"] or s["headline"] != first["headline"]
           for s in studies):
        raise ValueError(f"{caller}: the studies differ in states or headline")
    return first["headline"], first["references"]["steady_opt"]


def studies_pooled(*artifacts) -> str:
    """The settings run in every one of the given studies (on disjoint data seeds, the same
    states and windows), over all their seeds together: how many seeds reach the per-seed
    target, the mean, worst and best seed, the worst scenario, the collapsed ones."""
    studies = [load(path) for path in artifacts]
    headline, steady = comparable(studies, "studies_pooled")
    named = [{SAME_SETTING.get(name, name): v for name, v in s["variants"].items()}
             for s in studies]
    seeds = [seed for s in studies for seed in s["study"]["data_seeds"]]
    lines = [f"| variant | seeds at or above {TARGET} | mean y {window_label(headline)} over "
             f"seeds (of {steady:g}) | worst seed | best seed | worst scenario | scenarios "
             f"below {FLOOR} x steady | collapsed | plant samples / seed |",
             "|---" * 9 + "|"]
    for name in (n for n in named[0] if all(n in v for v in named)):
        runs = [seed for v in named for seed in v[name]["seeds"]]
        means = [run["mean"][headline] for run in runs]
        scenarios = [x for run in runs for x in run["per_state"]]
        worst = min(scenarios)
        lines.append(
            f"| {name} | {sum(m >= TARGET for m in means)} of {len(means)} | "
            f"**{sum(means) / len(means):.4f}** | {min(means):.4f} | {max(means):.4f} | "
            f"{worst:.4f} ({worst / steady:.2f}) | "
            f"{sum(x < FLOOR * steady for x in scenarios)} | "
            f"{sum(v[name]['n_collapsed'] for v in named)} | "
            f"{max(v[name]['max_plant_samples'] for v in named):,} |")
    return ("\n".join(lines)
            + f"\n\nData seeds {', '.join(map(str, seeds))} x {studies[0]['n_states']} initial "
              f"states; seeds at or above {TARGET}: a seed's mean over its states."
            + note(*artifacts))


def targets_by_seed_set(settings: dict, seed_sets, floor: float = FLOOR,
                        max_samples: int = MAX_SAMPLES) -> str:
    """Each setting on each set of data seeds against every target of the issue: each seed's
    mean at or above :data:`TARGET`, no scenario below :data:`FLOOR` x the steady optimum,
    none collapsed, at most :data:`MAX_SAMPLES` plant samples per seed (``floor`` and
    ``max_samples`` change the last two: a later issue's stricter targets).

    ``settings``: ``{label: [(artifact, variant name), ...]}``, the studies that hold the
    setting's seeds (the same states and headline in all); ``seed_sets``: tuples of data
    seeds, one row each per setting (none where the setting ran on none of them). A set
    that a setting's studies hold in part, or a seed held twice, is a ``ValueError``."""
    studies = {path: load(path) for runs in settings.values() for path, _ in runs}
    first = next(iter(studies.values()))
    headline, steady = comparable(list(studies.values()), "targets_by_seed_set")
    lines = [f"| setting | data seeds | mean y {window_label(headline)} per seed | seeds at or "
             f"above {TARGET} | worst scenario (of {steady:g}) | scenarios below {floor:g} x "
             f"steady | collapsed | plant samples / seed | every target |",
             "|---" * 9 + "|"]
    for label, runs in settings.items():
        by_seed = _runs_by_seed(label, runs, studies)
        for seeds in seed_sets:
            missing = [seed for seed in seeds if seed not in by_seed]
            if len(missing) == len(seeds):
                continue  # a set the setting was not run on
            if missing:
                raise ValueError(f"{label}: no run of data seed(s) {missing}")
            chosen = [by_seed[seed] for seed in seeds]
            means = [run["mean"][headline] for run in chosen]
            scenarios = [x for run in chosen for x in run["per_state"]]
            below = sum(x < floor * steady for x in scenarios)
            collapsed = sum(run["n_collapsed"] for run in chosen)
            samples = max(run["plant_samples"] for run in chosen)
            met = (all(m >= TARGET for m in means) and not below and not collapsed
                   and samples <= max_samples)
            lines.append(
                f"| {label} | {_seed_span(seeds)} | "
                f"{', '.join(f'{m:.4f}' for m in means)} "
                f"| {sum(m >= TARGET for m in means)} of {len(means)} | "
                f"{min(scenarios):.4f} ({min(scenarios) / steady:.2f}) | {below} | {collapsed} "
                f"| {samples:,} | {'**yes**' if met else 'no'} |")
    artifacts = list(dict.fromkeys(path for runs in settings.values() for path, _ in runs))
    return ("\n".join(lines)
            + f"\n\n{first['n_states']} initial states per seed; every target: every seed at "
              f"or above {TARGET}, no scenario below {floor:g} x the steady optimum, none "
              f"collapsed, at most {max_samples:,} plant samples per seed."
            + note(*artifacts))


def _seed_span(seeds) -> str:
    """A set of data seeds as a table names it: ``10``, ``5–9`` (consecutive) or ``1, 3``."""
    seeds = list(seeds)
    if len(seeds) == 1:
        return str(seeds[0])
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _runs_by_seed(label: str, runs, studies: dict) -> dict:
    """``{data seed: run}`` of a setting held by ``runs`` (``(artifact, variant)`` pairs on
    disjoint seeds); a seed held twice is a ``ValueError`` naming ``label``."""
    by_seed = {}
    for path, variant in runs:
        for run in studies[path]["variants"][variant]["seeds"]:
            if run["data_seed"] in by_seed:
                raise ValueError(f"{label}: data seed {run['data_seed']} held twice")
            by_seed[run["data_seed"]] = run
    return by_seed


def paired_by_seed(settings: dict, seeds) -> str:
    """Two settings on the same data seeds, seed by seed: each one's mean over the seeds,
    the sample standard deviation of its seeds' figures (how far one data seed's draw moves
    the figure), its worst seed and how many seeds miss :data:`TARGET`; then the second
    minus the first, seed by seed (mean, standard deviation, on how many seeds it is
    higher) and the correlation of the two settings' figures over the seeds (near 1: a seed
    low under one is low under the other; near 0: which seeds are low is a draw of the
    setting's fits, not of the data). ``settings``: ``{label: [(artifact, variant), ...]}``,
    exactly two; every seed must be held by both."""
    if len(settings) != 2:
        raise ValueError(f"paired_by_seed compares two settings; got {list(settings)}")
    studies = {path: load(path) for runs in settings.values() for path, _ in runs}
    headline, _ = comparable(list(studies.values()), "paired_by_seed")
    by_seed = {label: _runs_by_seed(label, runs, studies) for label, runs in settings.items()}
    missing = [seed for seed in seeds if any(seed not in runs for runs in by_seed.values())]
    if missing:
        raise ValueError(f"paired_by_seed: data seed(s) {missing} not held by both settings")
    figures = {label: np.array([runs[seed]["mean"][headline] for seed in seeds])
               for label, runs in by_seed.items()}
    (first, x), (second, y) = figures.items()
    span = _seed_span(seeds)
    lines = [f"| data seeds | setting | mean y {window_label(headline)} over seeds | sd over "
             f"seeds | worst seed | seeds under {TARGET} | correlation over seeds |",
             "|---" * 7 + "|"]
    for label, values in figures.items():
        lines.append(f"| {span} | {label} | {values.mean():.4f} | {values.std(ddof=1):.4f} | "
                     f"{values.min():.4f} | {int(np.sum(values < TARGET))} of {len(seeds)} | |")
    d = y - x
    mean_difference = round(float(d.mean()), 4) + 0.0  # + 0.0: a rounded -0.0 prints +0.0000
    lines.append(f"| {span} | the second minus the first, seed by seed | "
                 f"{mean_difference:+.4f} | {d.std(ddof=1):.4f} | higher on "
                 f"{int(np.sum(d > 0))} of {len(seeds)} | | {np.corrcoef(x, y)[0, 1]:+.2f} |")
    return ("\n".join(lines) + "\n\nsd: the sample standard deviation over the data seeds; "
            "correlation: Pearson's, of the two settings' figures over the same seeds.\n"
            + note(*sorted(studies)))


def study_per_seed(path=BEYOND_STEADY_STUDY) -> str:
    return per_seed_table(load(path)) + note(path)


def _dotted(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def study_lineage() -> str:
    """The steps of the beyond-steady investigation: each override file, its base, the keys it
    changes (its study aside), and its artifact's seeds and variants."""
    import tomllib

    folder = ROOT / "studies" / "beyond_steady"
    lines = ["| step (override file) | base | what it changes | its study: data seeds, variants |",
             "|---|---|---|---|"]
    for stem in LINEAGE:
        table = tomllib.loads((folder / f"{stem}.toml").read_text())
        base = table.get("base")
        changes = {k: v for k, v in _dotted(table).items()
                   if not k.startswith("study.") and k not in ("base", "name")}
        study = load(f"docs/results/{stem}_study.json")["study"]
        seeds = study["data_seeds"]
        # The root stands alone: a whole config, not a change.
        said = ("(a whole config: the setting as first measured)" if base is None else
                "; ".join(f"`{k} = {json.dumps(v)}`" for k, v in changes.items())
                or "(its study)")
        lines.append(f"| `{stem}.toml` | {f'`{base}`' if base else '-'} | {said} | "
                     f"{seeds[0]}-{seeds[-1]}; "
                     + ", ".join(study["variants"]) + " |")
    return "\n".join(lines) + note("studies/beyond_steady/*.toml", command="cat")


#: The investigation's steps, in the order they were taken.
LINEAGE = ("beyond_steady", "beyond_steady_robust", "beyond_steady_warm_start",
           "beyond_steady_aligned", "beyond_steady_confirm", "beyond_steady_learn_from_checks",
           "beyond_steady_learn_from_checks_15_19", "beyond_steady_switch_margin")



SECTIONS = {
    "study-distribution": study_distribution,
    "study-per-seed": study_per_seed,
    "robust-distribution": lambda: study_distribution(ROBUST_STUDY),
    "robust-per-seed": lambda: study_per_seed(ROBUST_STUDY),
    "warm-start-distribution": lambda: study_distribution(WARM_START_STUDY),
    "warm-start-per-seed": lambda: study_per_seed(WARM_START_STUDY),
    "aligned-distribution": lambda: study_distribution(ALIGNED_STUDY),
    "aligned-per-seed": lambda: study_per_seed(ALIGNED_STUDY),
    "confirm-distribution": lambda: study_distribution(CONFIRM_STUDY),
    "confirm-per-seed": lambda: study_per_seed(CONFIRM_STUDY),
    "from-checks-distribution": lambda: study_distribution(FROM_CHECKS_STUDY),
    "from-checks-per-seed": lambda: study_per_seed(FROM_CHECKS_STUDY),
    "ten-seeds": lambda: studies_pooled(FROM_CHECKS_STUDY, CONFIRM_STUDY),
    "fresh-15-19-distribution": lambda: study_distribution(FRESH_STUDY),
    "fresh-15-19-per-seed": lambda: study_per_seed(FRESH_STUDY),
    "fifteen-seeds": lambda: studies_pooled(FROM_CHECKS_STUDY, CONFIRM_STUDY, FRESH_STUDY),
    "margin-distribution": lambda: study_distribution(MARGIN_STUDY),
    "targets-by-seed-set": lambda: targets_by_seed_set(
        {"learn from checks": [(FROM_CHECKS_STUDY, "aligned + 7 rounds from the check runs"),
                               (CONFIRM_STUDY, "aligned + 7 rounds from the check runs"),
                               (FRESH_STUDY, "learn from checks")],
         "+ a random restart": [
             (FROM_CHECKS_STUDY, "aligned + 7 rounds from the check runs + a random restart"),
             (CONFIRM_STUDY, "aligned + 7 rounds from the check runs + a random restart")],
         "+ a restart with a switch margin of 0.01": [
             (MARGIN_STUDY, "learn from checks + a restart with a switch margin")]},
        [(5, 6, 7, 8, 9), (10, 11, 12, 13, 14), (15, 16, 17, 18, 19)]),
    "study-lineage": study_lineage,
    "time-blocks-distribution": lambda: study_distribution(TIME_BLOCKS_STUDY),
    "fast-seed-distribution": lambda: study_distribution(FAST_SEED_STUDY),
    "fast-seed-per-seed": lambda: study_per_seed(FAST_SEED_STUDY),
    "rejudge-per-seed": lambda: study_per_seed(REJUDGE_STUDY),
    # Issue 39's targets for the shipped setting: every seed >= 0.093, no scenario below the
    # steady optimum itself, at most 98,000 plant samples.
    "rejudge-targets": lambda: targets_by_seed_set(
        {"as shipped": [(FAST_SEED_STUDY, "fast seed"), (REJUDGE_CHOOSING_STUDY, "as shipped"),
                        (DEPLOY_CONFIRM_STUDY, "as shipped"), (REJUDGE_STUDY, "as shipped")]},
        [(9, 10, 11, 12, 13), (14, 15, 16, 17, 18, 19), (20, 21),
         (22, 23, 24, 25, 26, 27, 28, 29)],
        floor=1.0, max_samples=98_000),
    # The same targets over seeds 5-29 on one version of the code.
    "rejudge-5-29-targets": lambda: targets_by_seed_set(
        {"as shipped": [(REJUDGE_5_29_STUDY, "as shipped"), (DEPLOY_22_26_STUDY, "as shipped")]},
        [(5, 6, 7, 8), (9, 10, 11, 12, 13), (14, 15, 16, 17, 18, 19), (20, 21),
         (22, 23, 24, 25, 26, 27, 28, 29), tuple(range(5, 30))],
        floor=1.0, max_samples=98_000),
    "rejudge-5-29-distribution": lambda: study_distribution(REJUDGE_5_29_STUDY),
    "startup-checks-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(STARTUP_CHECKS_STUDY, "6 check runs")],
         STARTUP_CHECKS: [(STARTUP_CHECKS_STUDY, STARTUP_CHECKS)]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "startup-checks-per-seed": lambda: study_per_seed(STARTUP_CHECKS_STUDY),
    "startup-checks-distribution": lambda: study_distribution(STARTUP_CHECKS_STUDY),
    "early-stopping-distribution": lambda: study_distribution(EARLY_STOPPING_STUDY),
    "early-stopping-per-seed": lambda: study_per_seed(EARLY_STOPPING_STUDY),
    "startup-checks-confirm-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(REJUDGE_5_29_STUDY, "as shipped")],
         STARTUP_CHECKS: [(STARTUP_CHECKS_STUDY, STARTUP_CHECKS),
                          (STARTUP_CONFIRM_STUDY, STARTUP_CHECKS)]},
        [(5, 6, 7, 8, 9), (10, 11, 12, 13), tuple(range(5, 14))],
        floor=1.0, max_samples=98_000),
    "startups-apart-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(STARTUPS_APART_STUDY, "6 check runs")],
         STARTUP_CHECKS: [(STARTUPS_APART_STUDY, STARTUP_CHECKS)],
         STARTUPS_APART: [(STARTUPS_APART_STUDY, STARTUPS_APART)]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "startups-apart-distribution": lambda: study_distribution(STARTUPS_APART_STUDY),
    "startups-apart-per-seed": lambda: study_per_seed(STARTUPS_APART_STUDY),
    "startups-apart-confirm-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(REJUDGE_5_29_STUDY, "as shipped")],
         STARTUP_CHECKS: [(STARTUP_CHECKS_STUDY, STARTUP_CHECKS),
                          (STARTUP_CONFIRM_STUDY, STARTUP_CHECKS)],
         STARTUPS_APART: [(STARTUPS_APART_STUDY, STARTUPS_APART),
                          (STARTUPS_APART_CONFIRM_STUDY, STARTUPS_APART)]},
        [(5, 6, 7, 8, 9), (10, 11, 12, 13), tuple(range(5, 14))],
        floor=1.0, max_samples=98_000),
    "startups-short-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(REJUDGE_5_29_STUDY, "as shipped")],
         STARTUPS_APART: [(STARTUPS_APART_STUDY, STARTUPS_APART),
                          (STARTUPS_APART_CONFIRM_STUDY, STARTUPS_APART)],
         STARTUPS_SHORT: [(STARTUPS_SHORT_STUDY, STARTUPS_SHORT)]},
        [(5, 6, 7, 8, 9), (10,), tuple(range(5, 11))], floor=1.0, max_samples=98_000),
    "startups-short-per-seed": lambda: study_per_seed(STARTUPS_SHORT_STUDY),
    "two-candidates-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(REJUDGE_5_29_STUDY, "as shipped")],
         TWO_CANDIDATES: [(TWO_CANDIDATES_STUDY, TWO_CANDIDATES)]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "two-candidates-per-seed": lambda: study_per_seed(TWO_CANDIDATES_STUDY),
    "rounds-for-excitation-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(ROUNDS_FOR_EXCITATION_STUDY, "6 check runs")],
         ROUNDS_FOR_EXCITATION: [(ROUNDS_FOR_EXCITATION_STUDY, ROUNDS_FOR_EXCITATION)],
         "38,000 excitation samples, 9 rounds": [
             (ROUNDS_FOR_EXCITATION_STUDY, "38,000 excitation samples, 9 rounds")]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "rounds-for-excitation-per-seed": lambda: study_per_seed(ROUNDS_FOR_EXCITATION_STUDY),
    "rounds-for-excitation-distribution": lambda: study_distribution(
        ROUNDS_FOR_EXCITATION_STUDY),
    "rounds-for-excitation-confirm-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": list(SHIPPED_5_29),
         ROUNDS_FOR_EXCITATION: list(ROUNDS_FOR_EXCITATION_5_29)},
        [(5, 6, 7, 8, 9), tuple(range(10, 30)), tuple(range(5, 30))],
        floor=1.0, max_samples=98_000),
    "rounds-for-excitation-paired": lambda: paired_by_seed(
        {"6 check runs (as shipped)": list(SHIPPED_5_29),
         ROUNDS_FOR_EXCITATION: list(ROUNDS_FOR_EXCITATION_5_29)},
        tuple(range(5, 30))),
    "rounds-for-excitation-confirm-distribution": lambda: study_distribution(
        ROUNDS_FOR_EXCITATION_CONFIRM_STUDY),
    "eight-members-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(EIGHT_MEMBERS_STUDY, "6 check runs")],
         "8 members": [(EIGHT_MEMBERS_STUDY, "8 members")]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "eight-members-distribution": lambda: study_distribution(EIGHT_MEMBERS_STUDY),
    "rounds-and-members-targets": lambda: targets_by_seed_set(
        {"6 check runs (as shipped)": [(ROUNDS_AND_MEMBERS_STUDY, "6 check runs")],
         ROUNDS_FOR_EXCITATION: [(ROUNDS_FOR_EXCITATION_STUDY, ROUNDS_FOR_EXCITATION)],
         "8 members": [(EIGHT_MEMBERS_STUDY, "8 members")],
         ROUNDS_AND_MEMBERS: [(ROUNDS_AND_MEMBERS_STUDY, ROUNDS_AND_MEMBERS)]},
        [(5, 6, 7, 8, 9)], floor=1.0, max_samples=98_000),
    "rounds-and-members-distribution": lambda: study_distribution(ROUNDS_AND_MEMBERS_STUDY),
    "van-de-vusse-distribution": lambda: study_distribution(VAN_DE_VUSSE_STUDY),
    "van-de-vusse-per-seed": lambda: study_per_seed(VAN_DE_VUSSE_STUDY),
}
