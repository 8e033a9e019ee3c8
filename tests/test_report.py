"""The tables of the README and the docs are what the committed JSON artifacts render."""

import re
from pathlib import Path

import pytest

from jaxmpc import report
from reports import DOCUMENTS, SECTIONS


def render(text: str) -> str:
    return report.render(text, SECTIONS)


def differing_sections(text: str) -> list[str]:
    return report.differing_sections(text, SECTIONS)


MARKER = report.MARKER

README = Path(__file__).resolve().parent.parent / "README.md"


def _document_of(name: str) -> Path:
    return next(path for path in DOCUMENTS
                if any(m["name"] == name for m in MARKER.finditer(path.read_text())))


def test_every_table_section_is_in_a_document_and_rendered_from_its_artifacts():
    names = [m["name"] for path in DOCUMENTS for m in MARKER.finditer(path.read_text())]
    assert set(names) == set(SECTIONS)
    for path in DOCUMENTS:
        text = path.read_text()
        assert differing_sections(text) == [], f"{path.name}: run python -m reports"
        assert render(text) == text


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_a_number_or_word_edited_by_hand_is_caught(name):
    text = _document_of(name).read_text()
    match = next(m for m in MARKER.finditer(text) if m["name"] == name)
    body = match["body"]
    rows = body.find("|---")  # the first digit of the table's first data row (or of a line)
    start = body.index("\n", rows) if rows >= 0 else 0
    digit = re.compile(r"\d").search(body, start)
    if digit is None:  # a table of words: its first letter edited instead
        letter = re.compile(r"[a-z]").search(body, start)
        position = match.start("body") + letter.start()
        edited = text[:position] + text[position].upper() + text[position + 1:]
    else:
        position = match.start("body") + digit.start()
        edited = text[:position] + str((int(text[position]) + 1) % 10) + text[position + 1:]
    assert differing_sections(edited) == [name]


def test_the_side_by_side_table_of_benchmarks_results_md_is_rendered_too():
    results = README.parent / "benchmarks" / "results.md"
    text = results.read_text()
    assert "<!-- report:speed-baseline -->" in text
    assert differing_sections(text) == []


def test_an_unknown_section_is_an_error():
    with pytest.raises(ValueError, match="no renderer"):
        render("<!-- report:nope -->\n<!-- /report:nope -->")


def with_studies(monkeypatch, studies):
    """The topic modules read ``studies`` (``{path: artifact}``) instead of the checkout's."""
    import reports.artifacts
    import reports.beyond_steady

    for module in (reports.artifacts, reports.beyond_steady):
        monkeypatch.setattr(module, "load", studies)
    return reports.beyond_steady


def test_studies_pooled_counts_over_every_seed_of_both_studies(monkeypatch):
    def study(seeds, name, means, per_state, command):
        runs = [{"mean": {"h": m}, "per_state": p} for m, p in zip(means, per_state)]
        return {"headline": "h", "initial_states": [[0.0], [1.0]], "n_states": 2,
                "command": command,
                "references": {"steady_opt": 0.08}, "study": {"data_seeds": seeds},
                "variants": {name: {"seeds": runs, "n_collapsed": sum(
                    x < 0.04 for p in per_state for x in p), "max_plant_samples": 900},
                    "only here": {"seeds": [], "n_collapsed": 0, "max_plant_samples": 1}}}

    studies = {"a": study([1, 2], "robust, fresh seeds", [0.094, 0.090],
                          [[0.095, 0.093], [0.089, 0.091]], "cmd a"),
               "b": study([3], "robust", [0.080], [[0.13, 0.03]], "cmd b")}
    other = dict(studies["b"], variants={"robust": studies["b"]["variants"]["robust"]},
                 command="cmd c")
    topic = with_studies(monkeypatch, lambda path: studies.get(path, other))
    table = topic.studies_pooled("a", "c")
    row = next(line for line in table.splitlines() if line.startswith("| robust |"))
    # 1 of 3 seeds >= 0.093; the mean (0.094 + 0.090 + 0.080) / 3; the worst scenario 0.03,
    # the only one below 0.95 x 0.08, and collapsed.
    assert row == ("| robust | 1 of 3 | **0.0880** | 0.0800 | 0.0940 | 0.0300 (0.38) | 1 | 1 "
                   "| 900 |")
    assert "only here" not in table and "Data seeds 1, 2, 3 x 2" in table
    assert "`cmd a; cmd c`" in table
    studies["c"] = dict(other, initial_states=[[2.0], [1.0]])
    with pytest.raises(ValueError, match="differ in states"):
        topic.studies_pooled("a", "c")


def test_targets_by_seed_set_judges_each_set_of_seeds_against_every_target(monkeypatch):
    def run(seed, mean, per_state, samples=98_000):
        return {"data_seed": seed, "mean": {"h": mean}, "per_state": per_state,
                "n_collapsed": sum(x < 0.04 for x in per_state), "plant_samples": samples}

    def study(runs, name):
        return {"headline": "h", "initial_states": [[0.0], [1.0]], "n_states": 2,
                "command": f"cmd {name}",
                "references": {"steady_opt": 0.08}, "variants": {"v": {"seeds": runs}}}

    studies = {"a": study([run(1, 0.094, [0.095, 0.093]), run(2, 0.095, [0.096, 0.094])], "a"),
               "b": study([run(3, 0.094, [0.094, 0.075]), run(4, 0.093, [0.093, 0.093])], "b"),
               "c": study([run(1, 0.0931, [0.09, 0.09], samples=101_000),
                           run(2, 0.092, [0.09, 0.09])], "c")}
    topic = with_studies(monkeypatch, studies.__getitem__)
    table = topic.targets_by_seed_set(
        {"s": [("a", "v"), ("b", "v")], "t": [("c", "v")]}, [(1, 2), (3, 4)])
    rows = [line for line in table.splitlines() if line.startswith("| s |")
            or line.startswith("| t |")]
    assert rows == [
        "| s | 1–2 | 0.0940, 0.0950 | 2 of 2 | 0.0930 (1.16) | 0 | 0 | 98,000 | **yes** |",
        # 0.075 < 0.95 x 0.08 = 0.076: the floor fails though every mean is at the target.
        "| s | 3–4 | 0.0940, 0.0930 | 2 of 2 | 0.0750 (0.94) | 1 | 0 | 98,000 | no |",
        # Seeds 3-4 were not run with t: no row. Over the budget and a mean under the target.
        "| t | 1–2 | 0.0931, 0.0920 | 1 of 2 | 0.0900 (1.12) | 0 | 0 | 101,000 | no |"]
    assert "`cmd a; cmd b; cmd c`" in table
    with pytest.raises(ValueError, match=r"no run of data seed\(s\) \[5\]"):
        topic.targets_by_seed_set({"s": [("a", "v")]}, [(1, 5)])
    with pytest.raises(ValueError, match="data seed 1 held twice"):
        topic.targets_by_seed_set({"s": [("a", "v"), ("c", "v")]}, [(1, 2)])


def test_paired_by_seed_pairs_two_settings_seed_by_seed(monkeypatch):
    def study(means, name, first_seed=1):
        runs = [{"data_seed": first_seed + i, "mean": {"h": m}} for i, m in enumerate(means)]
        return {"headline": "h", "initial_states": [[0.0]], "command": f"cmd {name}",
                "references": {"steady_opt": 0.08}, "variants": {"v": {"seeds": runs}}}

    # b's seeds 1-3 are a's shifted by +0.001 (correlation 1), c's are a's reversed.
    studies = {"a": study([0.092, 0.094, 0.096], "a"), "b": study([0.093, 0.095], "b"),
               "b3": study([0.097], "b3", first_seed=3), "c": study([0.096, 0.094, 0.092], "c")}
    topic = with_studies(monkeypatch, studies.__getitem__)
    table = topic.paired_by_seed({"A": [("a", "v")], "B": [("b", "v"), ("b3", "v")]},
                                 (1, 2, 3))
    rows = [line for line in table.splitlines() if line.startswith("| 1–3 |")]
    assert rows == [
        "| 1–3 | A | 0.0940 | 0.0020 | 0.0920 | 1 of 3 | |",
        "| 1–3 | B | 0.0950 | 0.0020 | 0.0930 | 0 of 3 | |",
        "| 1–3 | the second minus the first, seed by seed | +0.0010 | 0.0000 | higher on 3 of "
        "3 | | +1.00 |"]
    assert "`cmd a; cmd b; cmd b3`" in table
    reversed_rows = topic.paired_by_seed({"A": [("a", "v")], "C": [("c", "v")]}, (1, 2, 3))
    assert reversed_rows.splitlines()[4].endswith("| -1.00 |")
    assert "+0.0000 | 0.0040 | higher on 1 of 3" in reversed_rows
    with pytest.raises(ValueError, match=r"data seed\(s\) \[3\] not held by both"):
        topic.paired_by_seed({"A": [("a", "v")], "B": [("b", "v")]}, (1, 2, 3))
    with pytest.raises(ValueError, match="compares two settings"):
        topic.paired_by_seed({"A": [("a", "v")]}, (1, 2))


def test_a_lever_beside_the_shipped_case_is_judged_by_each_seed_sets_rule(monkeypatch):
    import reports.artifacts
    import reports.honest_fit

    def seeds(ratios, worst, name):
        return {"command": f"cmd {name}", "initial_states": [[1.0, 2.0]],
                "per_seed": [{"data_seed": s, "ratio_to_best_constant": r,
                              "worst_scenario_ratio": w, "test_mae": 0.1}
                             for s, r, w in zip((4, 5), ratios, worst)],
                "mean_ratio": sum(ratios) / 2, "worst_seed_ratio": min(ratios),
                "worst_scenario_ratio": min(worst)}

    files = {"old": seeds([0.95, 1.0], [0.94, 0.99], "old"),
             "up": seeds([0.99, 1.01], [0.98, 1.0], "up"),
             "short": seeds([0.97, 1.05], [0.96, 1.0], "short")}
    for module in (reports.artifacts, reports.honest_fit):
        monkeypatch.setattr(module, "load", files.__getitem__)
    text = reports.honest_fit.lever_beside_shipped(
        [("choosing", "old", "short", "no lower"),
         ("held out", "old", "up", "no lower, every seed 0.98")])
    assert "| 4 | choosing | 0.950 / 0.940 | 0.970 / 0.960 | 0.1 / 0.1 |" in text
    assert "- choosing seeds: shipped 0.975" in text and text.count("**holds**.") == 2
    # Held out, a lever seed under 0.98 fails the rule though the mean and worst seed rose.
    text = reports.honest_fit.lever_beside_shipped(
        [("held out", "old", "short", "no lower, every seed 0.98")])
    assert "**does not hold**." in text and "`cmd old; cmd short`" in text
    # The rule of every seed at 0.98 alone: "up" holds it, "short" does not; the lever's
    # names are the caller's.
    text = reports.honest_fit.lever_beside_shipped(
        [("choosing", "old", "up", "every seed 0.98"),
         ("choosing", "old", "short", "every seed 0.98")], lever=("judged", "the judged fit"))
    assert "| judged: mean / worst scenario |" in text and "with the judged fit 1.000" in text
    assert text.count("**holds**.") == 1 and text.count("**does not hold**.") == 1
    files["moved"] = dict(files["up"], initial_states=[[0.0, 0.0]])
    with pytest.raises(ValueError, match="ran other seeds or states"):
        reports.honest_fit.lever_beside_shipped([("held out", "old", "moved", "no lower")])


def test_the_peers_lead_is_judged_per_budget_on_the_mean_and_the_worst_seed():
    from reports.peers import leads, over_seeds

    def seeds(*means):
        return {str(i): {"mean": m, "worst": m - 0.01, "collapsed": 0}
                for i, m in enumerate(means)}

    plant = {"label": "ours", "ours": {"ours", "ours too"}, "runs": {
        500: {"ours too": seeds(0.5)},                                # no peer ran here
        1000: {"ours": seeds(0.9, 0.8), "peer": seeds(0.85, 0.85)},   # worse worst seed
        2000: {"ours": seeds(0.9, 0.9), "peer": seeds(1.0, 0.85)},    # worse mean
        4000: {"ours": seeds(0.9, 0.9), "peer": seeds(0.8, 0.8), "other": seeds(0.89, 0.89),
               "ours too": seeds(0.95, 0.95)}}}  # our other settings are not peers
    assert leads(plant) == {1000: False, 2000: False, 4000: True}
    summary = over_seeds(seeds(0.9, 0.8))
    assert summary["mean"] == pytest.approx(0.85) and summary["worst_seed"] == 0.8
    assert summary["best_seed"] == 0.9 and summary["worst"] == pytest.approx(0.79)


def test_every_cited_artifact_records_its_own_command():
    """The docs cite each JSON artifact by the command it records: none is missing one."""
    from reports.artifacts import ROOT, command_of

    cited = set()
    for path in DOCUMENTS:
        for match in MARKER.finditer(path.read_text()):
            cited |= set(re.findall(r"`((?:benchmarks|docs/results)/[\w/]+\.json)`",
                                    match["body"]))
    assert len(cited) > 30
    for artifact in sorted(cited):
        if (ROOT / artifact).exists():
            assert command_of(artifact), artifact


def test_no_module_of_benchmarks_renders_a_document_or_is_over_300_lines():
    root = Path(__file__).resolve().parent.parent / "benchmarks"
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert len(text.splitlines()) <= 300, path.name
        assert "jaxmpc.report" not in text and "reports" not in text.split('"""', 2)[-1] \
            .replace("python -m reports", ""), path.name


def test_the_wheels_long_description_is_the_readme_with_no_link_that_needs_the_checkout():
    from reports.long_description import LONG_DESCRIPTION, long_description, render_long_description

    text = LONG_DESCRIPTION.read_text()
    assert text == render_long_description(), "run python -m reports"
    assert re.findall(r"\]\((?!https?://|#)[^)]+\)", text) == []
    assert long_description("see [the API](docs/api.md) and [PyPI](https://pypi.org) "
                            "![a figure](docs/f.png)") == (
        "see the API (`docs/api.md`) and [PyPI](https://pypi.org) "
        "*(Figure: a figure; `docs/f.png` in the source distribution.)*")
    import tomllib

    readme = tomllib.loads((README.parent / "pyproject.toml").read_text())["project"]["readme"]
    assert readme == LONG_DESCRIPTION.name


def test_the_seed_figure_draws_each_phase_from_its_artifact(tmp_path):
    """The benchmarks page's figure: one bar per measured side, its phases the medians the
    artifacts hold (the seed benchmark's rounds, the cache's modes)."""
    from statistics import median

    from reports import speed_figure
    from reports.artifacts import load

    rows = dict(speed_figure.rows())
    seed = load("benchmarks/seed.json")
    warm = rows[f"after ({seed['config']}, seed {seed['seed']}), warm"]
    assert warm["refits_s"] == median(p["refits_s"] for p in seed["after"]["phases"][1:])
    cold = rows[f"after ({seed['config']}, seed {seed['seed']}), cold"]
    assert cold["whole_process_s"] == seed["after"]["cold_s"]
    assert list(rows)[-1].startswith("cache warm")
    for seconds in rows.values():
        assert sum(seconds[p] for p in speed_figure.PHASES) <= seconds["whole_process_s"]
    speed_figure.plot(str(tmp_path / "seed.png"))
    assert (tmp_path / "seed.png").read_bytes()[:4] == b"\x89PNG"


def test_the_rematch_figure_draws_each_evaluation_and_control_from_its_artifact(tmp_path):
    """The rematch page's figure: every scenario of every evaluated variant, its seeds'
    means equal to the artifact's mean over seeds, as fractions of the reference."""
    from statistics import fmean

    from reports import rematch_figure
    from reports.artifacts import load

    rows = rematch_figure.evaluation_rows("chemostat")
    study = load("docs/results/rematch_chemostat_evaluation_cost_identification_study.json")
    of = study["references"][study["reference"]]
    ours = {r["variant"]: r for r in rows if r["method"] == "cost_identification"}
    assert sorted(ours) == sorted(study["variants"])
    for name, variant in study["variants"].items():
        over = variant["over_seeds"][study["headline"]]
        assert abs(fmean(ours[name]["seed_means"]) - over["mean"] / of) < 1e-12
        assert len(ours[name]["scenarios"]) == study["n_states"] * len(variant["seeds"])
        assert min(ours[name]["scenarios"]) == variant["worst_scenario"] / of
    rematch_figure.plot(str(tmp_path / "rematch.png"))
    assert (tmp_path / "rematch.png").read_bytes()[:4] == b"\x89PNG"


def test_the_rematchs_front_page_row_judges_the_goal_from_the_seeds_of_each_budget():
    """The goal of issue 43 per budget (ours ahead of the strongest peer on the mean and the
    worst seed), recomputed from each artifact's per-seed values, and the front page's row
    that replaces the earlier side by side on a plant the rematch has judged."""
    from statistics import fmean

    from reports import rematch
    from reports.artifacts import load

    budgets = {}
    for kind in ("budgets", "evaluation"):
        for method in rematch.PROTOCOL["methods"]["names"]:
            study = load(f"docs/results/rematch_chemostat_{kind}_{method}_study.json")
            for name, variant in study["variants"].items():
                if "without rounds" in name:
                    continue
                per_seed = [s["mean"][study["headline"]] for s in variant["seeds"]]
                budgets.setdefault(variant["max_plant_samples"], {})[method] = (
                    fmean(per_seed), min(per_seed))
    assert sorted(budgets) == rematch.PROTOCOL["plants"]["chemostat"]["budgets"]
    expected = {b: all(ours > peer for m, values in methods.items() if m != rematch.OURS
                       for ours, peer in zip(methods[rematch.OURS], values))
                for b, methods in budgets.items()}
    assert rematch.leads("chemostat") == expected
    what, value, page = rematch.headline("chemostat")
    assert f"at {sum(expected.values())} of 3 budgets" in value and page.endswith("rematch.md")
    assert all(m.replace("_", "-") in value for m in ("learned_dynamics", "deepc", "ours"))
    assert what in README.read_text()
