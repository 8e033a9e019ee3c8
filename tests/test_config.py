import dataclasses
from pathlib import Path

import pytest

from jaxmpc.config import config_from_dict, load_config
from jaxmpc.controller import ControllerSettings
from jaxmpc.experiment import prepare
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
    mlp = load_config(ROOT / "configs" / "mlp_dof4.toml")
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
         "closed_loop.initial_states must be finite"),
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


def test_the_robust_beyond_steady_config_is_the_studied_variant():
    # configs/beyond_steady_robust.toml is exactly the study variant whose numbers the README
    # reports: beyond_steady.toml with the variant's overrides (name and [study] aside).
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    base = load_config(root / "configs" / "beyond_steady.toml")
    robust = load_config(root / "configs" / "beyond_steady_robust.toml")
    variant = base
    for key, value in base.study.variants["iterate 3 rounds of 12, 6 checks of 25"].items():
        variant = variant.with_value(key, value)
    fields = [f for f in ("plant", "cost", "excitation", "features", "learning", "surrogate",
                          "controller", "guard", "closed_loop", "iterate")]
    assert all(getattr(variant, f) == getattr(robust, f) for f in fields)
    # configs/beyond_steady_warm_start.toml is the robust config's variant "robust +
    # warm-started refits", and its study runs on the same seeds, states and windows.
    warm = load_config(root / "configs" / "beyond_steady_warm_start.toml")
    variant = robust
    for key, value in robust.study.variants["robust + warm-started refits"].items():
        variant = variant.with_value(key, value)
    assert all(getattr(variant, f) == getattr(warm, f) for f in fields)
    assert warm.study.variants == {"warm-started refits": {}}
    assert warm.study == dataclasses.replace(robust.study, variants=warm.study.variants)
    # configs/beyond_steady_aligned.toml is the robust config's variant "robust + warm-started
    # refits + aligned blocks", on the same seeds, states and windows.
    aligned_config = load_config(root / "configs" / "beyond_steady_aligned.toml")
    variant = robust.with_values(
        robust.study.variants["robust + warm-started refits + aligned blocks"])
    assert all(getattr(variant, f) == getattr(aligned_config, f) for f in fields)
    assert aligned_config.study == dataclasses.replace(
        robust.study, variants={"aligned blocks": {}})
    # configs/beyond_steady_confirm.toml runs the warm-started config as shipped and the
    # robust one (warm_start off) on data seeds 10-14, every other study setting the same.
    confirm = load_config(root / "configs" / "beyond_steady_confirm.toml")
    assert all(getattr(confirm, f) == getattr(warm, f) for f in fields)
    rounds = "aligned + 7 rounds from the check runs"
    restart = rounds + " + a random restart"
    assert list(confirm.study.variants) == [
        "robust", "robust + warm-started refits",
        "robust + warm-started refits + aligned blocks", rounds, restart]
    assert confirm.study.variants["robust"] == {"iterate.warm_start": False}
    assert confirm.study.variants["robust + warm-started refits"] == {}
    # The variants run on both sets of seeds are the same settings in both studies.
    for name in ("robust + warm-started refits + aligned blocks", rounds, restart):
        assert all(getattr(confirm.with_values(confirm.study.variants[name]), f)
                   == getattr(robust.with_values(robust.study.variants[name]), f)
                   for f in fields)
    checked = robust.with_values(robust.study.variants[rounds]).iterate
    assert (checked.learn_from_checks, checked.n_states, checked.rounds) == (True, 0, 7)
    with_restart = robust.with_values(robust.study.variants[restart])
    assert with_restart.controller.search.n_starts == 2
    assert with_restart.iterate == checked
    # configs/beyond_steady_learn_from_checks.toml is that variant, its study the ten seeds
    # of both.
    from_checks = load_config(root / "configs" / "beyond_steady_learn_from_checks.toml")
    variant = robust.with_values(robust.study.variants[rounds])
    assert all(getattr(variant, f) == getattr(from_checks, f) for f in fields)
    assert from_checks.study == dataclasses.replace(
        robust.study, data_seeds=robust.study.data_seeds + confirm.study.data_seeds,
        variants=from_checks.study.variants)
    # Its second variant is the random restart of both studies with a switch margin.
    margin = from_checks.study.variants["learn from checks + a restart with a switch margin"]
    assert list(from_checks.study.variants) == ["learn from checks",
                                                "learn from checks + a restart with a switch margin"]
    with_margin = from_checks.with_values(margin)
    assert with_margin.controller.search == dataclasses.replace(
        with_restart.controller.search, switch_margin=0.01)
    assert all(getattr(with_margin, f) == getattr(with_restart, f) for f in fields
               if f != "controller")
    assert all(getattr(confirm.with_values(confirm.study.variants["robust"]), f)
               == getattr(robust, f) for f in fields)
    assert confirm.study.data_seeds == (10, 11, 12, 13, 14)
    assert confirm.study == dataclasses.replace(warm.study, data_seeds=(10, 11, 12, 13, 14),
                                                variants=confirm.study.variants)


def test_the_switch_margin_config_is_the_studied_variant():
    # configs/beyond_steady_switch_margin.toml is exactly the variant "learn from checks + a
    # restart with a switch margin" of beyond_steady_learn_from_checks.toml's study, its study
    # the fifteen seeds that variant was run on.
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    from_checks = load_config(root / "configs" / "beyond_steady_learn_from_checks.toml")
    margin = load_config(root / "configs" / "beyond_steady_switch_margin.toml")
    variant = from_checks.with_values(
        from_checks.study.variants["learn from checks + a restart with a switch margin"])
    fields = ("plant", "cost", "excitation", "features", "learning", "surrogate", "controller",
              "guard", "closed_loop", "iterate")
    assert all(getattr(variant, f) == getattr(margin, f) for f in fields)
    assert (margin.controller.search.n_starts, margin.controller.search.switch_margin) == (2, 0.01)
    assert margin.study == dataclasses.replace(
        from_checks.study, data_seeds=tuple(range(5, 20)), variants={"switch margin": {}})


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
