"""The fair rematch's protocol (issue 43, studies/rematch_protocol.toml) is what its study
files run, and its evaluation cases are disjoint from every case an artifact records."""

import glob
import json
import tomllib
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from jaxmpc.config import load_config
from jaxmpc.pipeline_steps import prepare

ROOT = Path(__file__).resolve().parent.parent
REMATCH = ROOT / "studies" / "rematch"
PROTOCOL = tomllib.loads((ROOT / "studies" / "rematch_protocol.toml").read_text())
RESERVED_DATA_SEEDS = set(range(30, 100))  # kept for outside checks (DEVELOPERS.md)
SEED_KEYS = ("data_seeds", "data_seed", "validation_seed")


def study_files(kind: str) -> dict[tuple[str, str], list[Path]]:
    """``{(plant, method): [files]}`` of the ``rematch_<plant>_<kind>_<method>[_<part>].toml``
    files."""
    found = defaultdict(list)
    for path in sorted(REMATCH.glob(f"rematch_*_{kind}_*.toml")):
        plant, rest = path.stem.removeprefix("rematch_").split(f"_{kind}_", 1)
        method = next((m for m in PROTOCOL["methods"]["names"] if rest.startswith(m)), None)
        assert method is not None, f"{path.name}: no method of the protocol in its name"
        found[(plant, method)].append(path)
    return found


def check_batch(config) -> int:
    """The plant samples of one batch of check runs (``[iterate.check]``)."""
    checks = config.iterate.check
    return checks.n_states * int(round(checks.t_final / prepare(config).plant.tau))


def plant_samples(config) -> int:
    """Every plant sample of one run: the excitation, then one batch of check runs for the
    first fit and one for each round."""
    per_batch = check_batch(config) if config.iterate.rounds else 0
    return config.excitation.n_samples + (1 + config.iterate.rounds) * per_batch


def recorded_cases():
    """Every data seed and state seed any artifact of the project records, and the
    initial states it lists, by file."""
    seeds, state_seeds, states = defaultdict(set), defaultdict(set), defaultdict(list)

    def walk(node, path):
        if isinstance(node, dict):
            for key, value in node.items():
                if key in SEED_KEYS:
                    for seed in (value if isinstance(value, list) else [value]):
                        if isinstance(seed, int):
                            seeds[path].add(seed)
                if key == "state_seed" and isinstance(value, int):
                    state_seeds[path].add(value)
                if key == "initial_states" and isinstance(value, list):
                    states[path].extend(v for v in value if isinstance(v, list))
                walk(value, path)
        elif isinstance(node, list):
            for value in node:
                walk(value, path)

    files = [Path(f) for pattern in ("docs/results/**/*.json", "benchmarks/**/*.json",
                                     "tests/data/*.json")
             for f in glob.glob(str(ROOT / pattern), recursive=True)]
    assert len(files) > 50  # the artifacts are there to be checked
    for path in files:
        walk(json.loads(path.read_text()), path.relative_to(ROOT).as_posix())
    return seeds, state_seeds, states


def test_the_validation_and_evaluation_cases_are_apart_and_not_reserved():
    validation, evaluation = PROTOCOL["validation"], PROTOCOL["evaluation"]
    assert not set(validation["data_seeds"]) & set(evaluation["data_seeds"])
    assert validation["state_seed"] != evaluation["state_seed"]
    for cases in (validation, evaluation):
        assert not set(cases["data_seeds"]) & RESERVED_DATA_SEEDS


@pytest.mark.parametrize("plant", sorted(PROTOCOL["plants"]))
def test_every_method_has_a_grid_of_one_size_on_the_validation_cases_only(plant):
    grids = {method: files for (name, method), files in study_files("validation").items()
             if name == plant}
    if not grids:
        pytest.skip(f"no validation grid written for {plant} yet")
    assert sorted(grids) == sorted(PROTOCOL["methods"]["names"]), (
        f"{plant}: every method of the protocol needs a validation grid")
    spec = PROTOCOL["plants"][plant]
    for method, files in grids.items():
        n_variants = 0
        for path in files:
            config = load_config(path)
            study = config.study
            assert list(study.data_seeds) == PROTOCOL["validation"]["data_seeds"], path.name
            assert study.state_seed == PROTOCOL["validation"]["state_seed"], path.name
            assert not study.spec_states and study.n_random_states == spec["n_states"]
            n_variants += len(study.variants)
            for overrides in study.variants.values():
                variant = config.with_values(overrides)
                assert variant.method.name == method, (path.name, overrides)
                assert plant_samples(variant) == spec["main_budget"], (path.name, overrides)
                assert not any(key.startswith(("iterate", "excitation.n_samples"))
                               for key in overrides), "the rounds and the budget are shared"
        assert n_variants == PROTOCOL["methods"]["grid_size"], (plant, method, n_variants)


def test_the_evaluation_cases_are_disjoint_from_every_recorded_case():
    evaluation = PROTOCOL["evaluation"]
    seeds, state_seeds, states = recorded_cases()
    # The evaluation runs themselves, and the controls on the evaluation states (they learn
    # nothing, so they choose nothing: checked below).
    evaluation_files = {f"docs/results/{p.stem}_study.json"
                        for pattern in ("rematch_*_evaluation_*.toml", "rematch_*_budgets_*.toml",
                                        "rematch_*_ceilings.toml")
                        for p in REMATCH.glob(pattern)}
    for path, used in seeds.items():
        if path not in evaluation_files:
            assert not used & set(evaluation["data_seeds"]), (path, sorted(used))
    for path, used in state_seeds.items():
        if path not in evaluation_files:
            assert evaluation["state_seed"] not in used, path
    # The states themselves, drawn as a study draws them, are none that any artifact lists.
    for plant, spec in PROTOCOL["plants"].items():
        box = prepare(load_config(ROOT / "configs" / f"{spec['base']}.toml")).spec
        drawn = np.random.default_rng(evaluation["state_seed"]).uniform(
            box.state_lo, box.state_hi, size=(spec["n_states"], len(box.state_lo)))
        for path, listed in states.items():
            listed = [s for s in listed if len(s) == drawn.shape[1]]
            if listed and path not in evaluation_files:
                distance = np.abs(np.asarray(listed, float)[:, None] - drawn[None]).max(-1)
                assert distance.min() > 1e-9, (plant, path)


def test_each_evaluation_runs_the_setting_its_validation_chose_with_and_without_rounds():
    from reports.rematch import grid_runs, validation_winner

    evaluations = study_files("evaluation")
    for (plant, method), files in evaluations.items():
        spec = PROTOCOL["plants"][plant]
        (path,) = files
        config = load_config(path)
        study = config.study
        assert list(study.data_seeds) == PROTOCOL["evaluation"]["data_seeds"], path.name
        assert study.state_seed == PROTOCOL["evaluation"]["state_seed"], path.name
        assert not study.spec_states and study.n_random_states == spec["n_states"]
        winner = validation_winner(grid_runs(plant, method))
        chosen, without = study.variants
        assert chosen == winner and without == f"{winner}, without rounds", path.name
        grid = {name: (load_config(f), overrides) for f in study_files("validation")[
            (plant, method)] for name, overrides in load_config(f).study.variants.items()}
        base, overrides = grid[winner]
        same = base.with_values(overrides)
        ran = config.with_values(study.variants[chosen])
        assert ran.same(same, ("surrogate", "controller", "iterate", "excitation", "features",
                               "learning")), path.name
        alone = config.with_values(study.variants[without])
        assert alone.iterate.rounds == 0
        for variant in (ran, alone):
            assert plant_samples(variant) == spec["main_budget"], path.name


def planner(search) -> tuple:
    """What a search does with its budget: the fields its solver reads (a setting another
    solver reads, left over from a grid's base, is not a difference)."""
    return (search.solver, search.n_starts, search.budget,
            search.initial_step if "torczon" in search.solver else None,
            search.gradient_learning_rate if search.needs_gradient else None,
            search.temperature if search.solver == "mppi" else None)


def test_the_ceilings_plan_on_the_true_plant_with_the_planners_of_the_grids():
    """The controls (item 4) learn nothing, run on the evaluation states, share the grids'
    horizon, profile and cost, and time each planner at a budget some grid gives it."""
    ceilings = sorted(REMATCH.glob("rematch_*_ceilings.toml"))
    assert ceilings, "the controls of the rematch have a study file"
    for path in ceilings:
        plant = path.stem.removeprefix("rematch_").removesuffix("_ceilings")
        spec, config = PROTOCOL["plants"][plant], load_config(path)
        study = config.study
        assert set(study.data_seeds) <= set(PROTOCOL["evaluation"]["data_seeds"]), path.name
        assert study.state_seed == PROTOCOL["evaluation"]["state_seed"], path.name
        assert not study.spec_states and study.n_random_states == spec["n_states"]
        grid = [load_config(f).with_values(overrides)
                for (name, _), files in study_files("validation").items() if name == plant
                for f in files for overrides in load_config(f).study.variants.values()]
        assert grid, f"{plant}: the ceilings need the validation grids"
        judged = ("t_final", "windows", "metric", "reference")
        assert all(getattr(study, k) == getattr(g.study, k) for g in grid for k in judged)
        planned = {(planner(g.controller.search), g.controller.profile) for g in grid}
        reference, *planners = study.variants.values()
        for overrides in (reference, *planners):
            variant = config.with_values(overrides)
            assert variant.method.name == "model", (path.name, overrides)
            model = variant.method.settings.plant
            assert not (model.name or model.factory), "the true plant: the config's own"
            assert all(variant.same(g, ("features", "cost", "plant")) and
                       variant.controller.profile.horizon == g.controller.profile.horizon
                       for g in grid)
        for overrides in planners:  # a search and a profile that some variant of a grid plans with
            c = config.with_values(overrides).controller
            assert (planner(c.search), c.profile) in planned, overrides
        assert config.with_values(reference).controller.search.needs_gradient


def test_below_the_main_budget_each_method_runs_its_chosen_setting_by_the_budgets_rule():
    """Every ``rematch_<plant>_budgets_<method>.toml`` runs the validation winner at each
    budget below the main one, once, with the rounds and excitation of the protocol's rule,
    on the first evaluation seeds and the evaluation states."""
    from reports.rematch import budget_overrides, grid_runs, validation_winner

    lower = PROTOCOL["lower_budgets"]
    assert set(lower["data_seeds"]) <= set(PROTOCOL["evaluation"]["data_seeds"])
    for (plant, method), files in study_files("budgets").items():
        spec = PROTOCOL["plants"][plant]
        (path,) = files
        config = load_config(path)
        study = config.study
        assert list(study.data_seeds) == lower["data_seeds"], path.name
        assert study.state_seed == PROTOCOL["evaluation"]["state_seed"], path.name
        assert not study.spec_states and study.n_random_states == spec["n_states"]
        winner = validation_winner(grid_runs(plant, method))
        grid = {name: (load_config(f), overrides) for f in study_files("validation")[
            (plant, method)] for name, overrides in load_config(f).study.variants.items()}
        base, overrides = grid[winner]
        chosen = base.with_values(overrides)
        batch = check_batch(chosen)
        budgets = []
        for name, variant_overrides in study.variants.items():
            ran = config.with_values(variant_overrides)
            assert name.startswith(winner), (path.name, name)
            assert ran.same(chosen, ("surrogate", "controller", "features", "learning")), name
            budget = plant_samples(ran)
            rule = budget_overrides(plant, budget, chosen.iterate.rounds, batch)
            assert (ran.iterate.rounds, ran.excitation.n_samples) == (
                rule["iterate.rounds"], rule["excitation.n_samples"]), name
            budgets.append(budget)
        assert sorted(budgets) == [b for b in spec["budgets"] if b != spec["main_budget"]]


def test_the_budgets_rule_gives_the_main_budget_its_rounds_and_splits_the_lower_ones():
    from reports.rematch import budget_overrides

    assert budget_overrides("chemostat", 30000, 4, 1200) == {
        "iterate.rounds": 4, "excitation.n_samples": 24000}
    assert budget_overrides("chemostat", 15000, 4, 1200) == {
        "iterate.rounds": 1, "excitation.n_samples": 12600}
    assert budget_overrides("chemostat", 7500, 4, 1200) == {
        "iterate.rounds": 0, "excitation.n_samples": 7500}
    assert budget_overrides("cstr", 98000, 7, 6000) == {
        "iterate.rounds": 7, "excitation.n_samples": 50000}
    assert budget_overrides("cstr", 25000, 7, 6000) == {
        "iterate.rounds": 1, "excitation.n_samples": 13000}
    with pytest.raises(ValueError, match="budget = 20000"):
        budget_overrides("chemostat", 20000, 4, 1200)


def test_the_shipped_learned_dynamics_config_is_the_rematchs_choice_without_rounds():
    """``jaxmpc run chemostat_learned_dynamics`` runs the setting the rematch chose on the
    chemostat's validation cases, on the same excitation as ``configs/chemostat.toml``: the
    evaluation's row without rounds."""
    shipped = load_config("chemostat_learned_dynamics")
    evaluation = load_config(REMATCH / "rematch_chemostat_evaluation_learned_dynamics.toml")
    _, without = evaluation.study.variants
    alone = evaluation.with_values(evaluation.study.variants[without])
    assert shipped.iterate.rounds == alone.iterate.rounds == 0
    assert shipped.same(alone, ("plant", "cost", "features", "controller", "excitation",
                                "learning"))
    assert shipped.same(load_config("chemostat"), ("plant", "cost", "excitation", "features"))


def test_every_rematch_run_used_its_budget_and_no_variant_over_it_is_chosen():
    """Item 6 of the protocol, from what the artifacts record: every run of an evaluation
    used the main budget and every run below it a lower budget of the protocol; a validation
    variant over the main budget (ours' "deploy all rows" on the CSTR: its all-rows fit is
    checked by a batch of check runs of its own every round) is out of the grid."""
    from reports.rematch import artifact_of, grid_runs, validation_winner

    checked = 0
    for kind in ("validation", "evaluation", "budgets"):
        for (plant, method), files in study_files(kind).items():
            spec = PROTOCOL["plants"][plant]
            runs = grid_runs(plant, method) if kind == "validation" else {}
            for path in files:
                artifact = ROOT / artifact_of(path)
                if not artifact.exists():
                    continue
                for name, variant in json.loads(artifact.read_text())["variants"].items():
                    samples = variant["max_plant_samples"]
                    checked += 1
                    if kind == "budgets":
                        assert samples in spec["budgets"] and samples < spec["main_budget"]
                    elif kind == "evaluation" or samples <= spec["main_budget"]:
                        assert samples == spec["main_budget"], (path.name, name, samples)
                    else:
                        assert runs[name]["over_budget"] and validation_winner(runs) != name
    assert checked > 30  # the chemostat's 30 runs and more
