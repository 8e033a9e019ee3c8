import dataclasses
from pathlib import Path

import pytest

from jaxmpc.config import config_from_dict, load_config
from jaxmpc.migrations import upgrade_config
from jaxmpc.controller import ControllerSettings
from jaxmpc.pipeline import prepare
from jaxmpc.features import MomentFeatures
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.surrogates import ForestSettings, MLPTrainSettings

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
CSTR = {"plant": {"name": "cstr"}}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_validate_against_their_plant(path):
    config = load_config(path)
    assert config.name == path.stem
    setup = prepare(config)
    assert config.closed_loop.scenario_states(setup.spec).shape[0] >= 6


def test_sections_are_the_library_values():
    a = load_config(ROOT / "configs" / "paper_dof2.toml")
    b = load_config(ROOT / "configs" / "paper_dof4.toml")
    assert a.controller == ControllerSettings(
        MomentFeatures(100, 3), InputProfile(100, (0, 10)), Search("torczon", 1, 30))
    assert b.controller.profile.knots == (0, 5, 10, 20)
    assert (b.controller.search.n_starts, b.controller.search.n_iterations) == (3, 50)
    assert a.surrogate.settings == ForestSettings(100, 1200, spread_weight=1.0)
    assert a.cost.options == {"alpha": 0.0}
    # One features value for the learning set and the controller.
    assert a.controller.features is a.features
    mlp = load_config(ROOT / "studies" / "surrogates" / "mlp_dof4.toml")
    assert isinstance(mlp.surrogate.settings, MLPTrainSettings)


def test_default_knots_are_a_ramp_over_the_horizon():
    config = config_from_dict({**CSTR, "features": {"horizon": 40}})
    assert config.controller.profile.knots == (0, 39)
    assert InputProfile(1).knots == (0,)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"features": {"horizon": 100, "horizn": 3}}, r"unknown key\(s\) \['horizn'\] in \[features\]"),
        ({"plantt": {}}, r"unknown section\(s\) \['plantt'\]"),
        ({"features": {"n_moments": 0}}, r"\[features\] n_moments"),
        ({"features": {"horizon": "100"}}, "features.horizon must be an integer"),
        ({"controller": {"profile": {"knots": [0, 200]}}}, "knots must lie inside the horizon"),
        ({"controller": {"profile": {"knots": [0, 10, 5]}}}, "strictly increasing"),
        ({"controller": {"profile": {"horizon": 50}}}, "controller.profile.horizon is set by"),
        ({"controller": {"search": {"solver": "newton"}}}, r"\[controller.search\] solver"),
        ({"controller": {"search": {"n_starts": 0}}}, r"\[controller.search\] n_starts"),
        ({"surrogate": {"kind": "svm"}}, "surrogate.kind"),
        ({"surrogate": {"kind": "forest", "mlp": {"widths": [8]}}},
         r"\[surrogate.mlp\] is the table of surrogate kind 'mlp'"),
        ({"surrogate": {"kind": "forest", "forest": {"widths": [8]}}},
         r"unknown key\(s\) \['widths'\] in \[surrogate.forest\]"),
        ({"surrogate": {"n_estimators": 3}}, "unknown key 'n_estimators' in \\[surrogate\\]"),
        ({"surrogate": {"kind": "forest"}, "controller": {"search": {"solver": "gradient"}}},
         "needs a differentiable surrogate"),
        ({"closed_loop": {"t_final": -1.0}}, r"\[closed_loop\] t_final"),
        ({"learning": {"test_fraction": 1.5}}, r"\[learning\] test_fraction"),
        ({"features": {"n_subwindows": 3}}, "n_subwindows"),
        ({"controller": {"profile": {"kind": "spline"}}}, "profile must be one of"),
        ({"excitation": {"bound_probability": 2.0}}, r"\[excitation\] bound_probability"),
        ({"excitation": {"kind": "chirp"}}, r"\[excitation\] kind"),
        ({"iterate": {"rounds": -1}}, r"\[iterate\] rounds"),
        ({"guard": {"drift_threshold": -1.0}}, r"\[guard\] drift_threshold"),
    ],
)
def test_bad_configs_name_the_key(data, message):
    with pytest.raises(ValueError, match=message):
        config_from_dict({**CSTR, **data})


@pytest.mark.parametrize(
    "data, message",
    [
        ({"plant": {}}, r"\[plant\] needs exactly one of name"),
        ({"plant": {"name": "reactor9"}}, "plant.name must be one of"),
        ({"plant": {"factory": "no_colon_here"}}, "plant.factory must be"),
        ({"plant": {"factory": "jaxmpc_missing_module:make"}}, "cannot import module"),
        ({"plant": {"factory": "jaxmpc.plants:no_such_plant"}}, "has no function 'no_such_plant'"),
        ({"plant": {"factory": "missing.py:make"}}, "file not found"),
        ({"plant": {"factory": "jaxmpc.costs:economic_cost"}},
         "must return a jaxmpc Plant or PlantSpec; got function"),
        ({"plant": {"name": "cstr", "options": {"integrator": "euler"}}}, "integrator must be"),
        ({"plant": {"name": "cstr", "options": {"colour": "red"}}}, "plant.options"),
        ({"cost": {"name": "economic", "options": {"output_index": 3}}},
         "output_index=3 but the plant has n_y=1"),
        ({"cost": {"factory": "jaxmpc.plants:cstr_output"}}, "cost"),
        ({"cost": {"name": "tracking", "options": {"reference": [0.1, 0.2]}}},
         "reference has 2 value"),
        ({"closed_loop": {"initial_states": [[0.1, 0.2]]}},
         "closed_loop.initial_states must have shape"),
        ({"closed_loop": {"initial_states": [[0.1, float("nan"), 0.1]]}},
         r"closed_loop.initial_states\[0\]\[1\] must be finite"),
        ({"closed_loop": {"t_final": 1.0}}, "closed_loop.t_final = 1.0 is 50 samples"),
        ({"closed_loop": {"state_grid": [2, 2]}}, "closed_loop.state_grid needs one count"),
        ({"guard": {"fallback": [0.1, 0.2]}}, "guard.fallback must have 1 value"),
        ({"excitation": {"n_samples": 150}}, "excitation.n_samples = 150 is too short"),
        ({"excitation": {"x0": [0.1]}}, "excitation.x0 must have shape"),
    ],
)
def test_bad_configs_fail_before_any_data(data, message):
    with pytest.raises(ValueError, match=message):
        prepare(config_from_dict({**CSTR, **data}))


def test_bad_user_files(tmp_path):
    (tmp_path / "broken.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / "costs.py").write_text(
        "import jax.numpy as jnp\n"
        "def vector_cost():\n    return lambda y, u: y[:, 0]\n")
    with pytest.raises(ValueError, match="importing .*broken.py.* failed"):
        prepare(config_from_dict({"plant": {"factory": "broken.py:make"}}, tmp_path))
    with pytest.raises(ValueError, match="cost must return a scalar"):
        prepare(config_from_dict({**CSTR, "cost": {"factory": "costs.py:vector_cost"}},
                                 tmp_path))


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[features\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(bad)


def test_with_value_follows_dotted_paths():
    config = config_from_dict({**CSTR, "controller": {"profile": {"knots": [0, 10]}}})
    changed = config.with_value("controller.search.n_starts", 4)
    assert changed.controller.search.n_starts == 4
    assert changed.controller.profile.knots == (0, 10)
    assert config.with_value("cost.options.alpha", 0.3).cost.options == {"alpha": 0.3}


SETTING_SECTIONS = ("plant", "cost", "excitation", "features", "learning", "surrogate",
                    "controller", "guard", "closed_loop", "iterate")
#: Every study artifact and the override file that resolves to the config it recorded:
#: ``studies/<folder>/<stem>.toml`` (one folder per lineage) for
#: ``docs/results/<stem>_study.json``.
STUDY_FILES = sorted((ROOT / "studies").glob("*/*.toml"))
STUDY_ARTIFACTS = sorted((ROOT / "docs" / "results").glob("*_study.json"))


def same_settings(a, b) -> bool:
    return a.name == b.name and a.same(b, SETTING_SECTIONS + ("study",))


@pytest.mark.parametrize("artifact", STUDY_ARTIFACTS, ids=lambda p: p.stem)
def test_each_study_artifact_records_its_resolved_override_file(artifact):
    import json

    stem = artifact.stem.removesuffix("_study")
    overrides = [p for p in STUDY_FILES if p.stem == stem]
    assert len(overrides) == 1, f"no override file (or several) for {artifact.name}"
    override = overrides[0]
    summary = json.loads(artifact.read_text())
    table = summary["config"]
    if summary["format"] < 2:  # study format 1 recorded configs of format 1
        table = upgrade_config(table)
    assert same_settings(load_config(override), config_from_dict(table))


@pytest.mark.parametrize("path", STUDY_FILES, ids=lambda p: p.stem)
def test_study_override_files_are_short_and_resolve(path):
    text = path.read_text()
    # One base per file, but the lineage's root: the setting as it was measured, in full
    # (the shipped setting has since moved on, and a base cannot remove its [iterate.check]).
    root = path == ROOT / "studies" / "beyond_steady" / "beyond_steady.toml"
    bases = text.count("\nbase = ") + text.startswith("base = ")
    assert bases == (0 if root else 1), "one base per file (none at the lineage's root)"
    load_config(path)


def test_the_beyond_steady_setting_is_the_switch_margin_variant():
    # configs/beyond_steady.toml is exactly the variant "learn from checks + a restart with a
    # switch margin" of the learn-from-checks config, its study the fifteen seeds that variant
    # was run on (docs/results/beyond_steady_switch_margin_study.json).
    from_checks = load_config(ROOT / "studies" / "beyond_steady"
                              / "beyond_steady_switch_margin.toml")
    setting = load_config("beyond_steady")
    variant = from_checks.with_values(
        from_checks.study.variants["learn from checks + a restart with a switch margin"])
    # The same but for the split: the shipped setting splits by time blocks since config
    # format 2; its lineage keeps the shuffled split it was measured with.
    sections = tuple(s for s in SETTING_SECTIONS if s != "learning")
    # And for the faster seed (2026-12-18): Tsit5 ("auto") and 20-epoch refits.
    faster = variant.with_values({"plant.options.integrator": "auto",
                                  "surrogate.mlp.refit_epochs": 20})
    assert setting.same(faster, sections)
    assert variant.plant.options["integrator"] == "kvaerno5"
    assert variant.surrogate.settings.refit_epochs == 50
    assert (variant.learning.split, setting.learning.split) == ("shuffled_windows",
                                                                "time_blocks")
    assert (setting.controller.search.n_starts, setting.controller.search.switch_margin) == (
        2, 0.01)
    assert setting.study == dataclasses.replace(
        from_checks.study, data_seeds=tuple(range(5, 20)), variants={"switch margin": {}})


def test_surrogate_study_files_are_the_results_table_configs():
    import json

    for path in sorted((ROOT / "studies" / "surrogates").glob("*.toml")):
        recorded = json.loads((ROOT / "docs" / "results" / "configs"
                               / f"{path.stem}.json").read_text())["config"]
        assert same_settings(load_config(path), config_from_dict(recorded))


def test_built_in_names_resolve_and_configs_is_a_short_menu():
    from jaxmpc.config import builtin_settings, describe

    builtin = builtin_settings()
    assert len(builtin) <= 8 and {"paper_dof2", "mlp_dof2", "beyond_steady"} <= set(builtin)
    assert all(describe(path) for path in builtin.values())
    assert load_config("paper_dof2").to_dict() == load_config(
        ROOT / "configs" / "paper_dof2.toml").to_dict()
    with pytest.raises(ValueError, match="no built-in setting of that name.*paper_dof2"):
        load_config("paper_dof3")


def test_base_overrides_merge_and_bad_bases_name_the_file(tmp_path):
    (tmp_path / "a.toml").write_text('base = "paper_dof2"\nname = "a"\n'
                                     '[controller.search]\nn_starts = 4\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\nname = "b"\n[excitation]\n'
                                     'n_samples = 3000\n')
    b, paper = load_config(tmp_path / "b.toml"), load_config("paper_dof2")
    assert b.name == "b" and b.controller.search.n_starts == 4
    assert b.excitation.n_samples == 3000 and b.features == paper.features
    (tmp_path / "unknown.toml").write_text('base = "nowhere.toml"\n')
    with pytest.raises(ValueError, match="unknown.toml.*base 'nowhere.toml'"):
        load_config(tmp_path / "unknown.toml")
    (tmp_path / "c1.toml").write_text('base = "c2.toml"\n')
    (tmp_path / "c2.toml").write_text('base = "c1.toml"\n')
    with pytest.raises(ValueError, match="c1.toml.*cycle"):
        load_config(tmp_path / "c1.toml")
    (tmp_path / "typo.toml").write_text('base = "a.toml"\n[excitation]\nn_sample = 3\n')
    with pytest.raises(ValueError, match=r"typo.toml: unknown key\(s\) \['n_sample'\]"):
        load_config(tmp_path / "typo.toml")
    (tmp_path / "bad.toml").write_text("base = 3\n")
    with pytest.raises(ValueError, match="bad.toml.*base must be"):
        load_config(tmp_path / "bad.toml")
    # A study's variants are replaced whole, not merged: the file names its own runs.
    (tmp_path / "s.toml").write_text('base = "beyond_steady"\n[study.variants.only]\n')
    assert list(load_config(tmp_path / "s.toml").study.variants) == ["only"]


def test_with_values_is_the_chained_with_value():
    config = load_config(Path(__file__).resolve().parent.parent / "configs" / "paper_dof2.toml")
    changes = {"excitation.n_samples": 3000, "surrogate.forest.n_estimators": 7,
               "controller.profile.knots": (0, 20)}
    chained = config
    for key, value in changes.items():
        chained = chained.with_value(key, value)
    assert config.with_values(changes).to_dict() == chained.to_dict()
    with pytest.raises(ValueError, match="bogus"):
        config.with_values({"excitation.n_samples": 3000, "excitation.bogus": 1})


def test_an_override_that_changes_the_surrogate_kind_drops_the_bases_kind_table(tmp_path):
    # configs/chemostat.toml has a [surrogate.forest] table; an override with another kind
    # starts from that kind's defaults and its own table (without the forest's, which an MLP
    # could not read), and keeps the base's other sections.
    (tmp_path / "mlp.toml").write_text('base = "chemostat"\n[surrogate]\nkind = "mlp"\n'
                                       '[surrogate.mlp]\nwidths = [16]\n')
    config = load_config(tmp_path / "mlp.toml")
    assert config.surrogate.kind == "mlp" and config.surrogate.settings.widths == (16,)
    assert config.excitation == load_config("chemostat").excitation
    # The same kind merges as before: the base's table stays, the override's keys win.
    (tmp_path / "forest.toml").write_text('base = "chemostat"\n[surrogate]\nkind = "forest"\n'
                                          '[surrogate.forest]\nn_estimators = 7\n')
    forest = load_config(tmp_path / "forest.toml").surrogate.settings
    assert (forest.n_estimators, forest.max_leaf_nodes) == (7, 1200)


def test_the_chemostat_lever_confirmed_on_the_held_out_draw_is_the_one_chosen():
    # The variant "deploy all rows, 3 rounds on check runs" that the choosing members chose
    # (docs/results/chemostat_family_choosing_levers.json) is the one its confirmation on the
    # held-out draw ran (chemostat_held_out_20_rounds.toml), on the shipped chemostat.
    shipped = load_config("chemostat")
    name = "deploy all rows, 3 rounds on check runs"
    chosen, confirmed = (load_config(ROOT / "studies" / "plant_family" / f"{study}.toml")
                         .study.variants[name]
                         for study in ("chemostat_choosing_levers",
                                       "chemostat_held_out_20_rounds"))
    assert chosen == confirmed
    lever = shipped.with_values(chosen)
    assert not lever.same(shipped, ("learning", "iterate"))
    assert lever.same(shipped, tuple(s for s in SETTING_SECTIONS
                                     if s not in ("learning", "iterate")))
    assert lever.iterate.check.learn_from_checks and lever.iterate.rounds == 3


@pytest.mark.parametrize("name, chosen_in, variant", [
    ("mlp_wide", "mlp_wide_rounds_levers", "honest fit, 3 rounds on 9 check runs"),
])
def test_the_mlp_paths_shipped_lever_is_the_one_chosen_and_confirmed(name, chosen_in, variant):
    # The surrogate comparison's MLP setting ships the variant its choosing seeds (4-6)
    # chose, the one its confirmation (studies/honest_fit/<name>_confirm.toml) ran.
    studies = ROOT / "studies" / "honest_fit"
    chosen, confirmed = (load_config(studies / f"{study}.toml").study.variants[variant]
                         for study in (chosen_in, f"{name}_confirm"))
    assert chosen == confirmed
    shipped = load_config(ROOT / "studies" / "surrogates" / f"{name}.toml")
    base = load_config(studies / f"{name}_confirm.toml")
    lever = base.with_values(chosen)
    assert lever.same(shipped, SETTING_SECTIONS)
    assert shipped.iterate.check.learn_from_checks and shipped.learning.deploy == "all_rows"
    assert shipped.surrogate.settings.validation == "time_blocks"
