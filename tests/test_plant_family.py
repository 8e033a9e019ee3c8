"""The chemostat family: members drawn reproducibly over the box, each a valid plant whose
reference, the textbook best constant dilution rate, is checked against a grid of constant
inputs held on the plant itself."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.plant import simulate
from jaxmpc.plants.chemostat import (
    CHEMOSTAT_FAMILY_BOX,
    ChemostatParameters,
    chemostat_family,
    chemostat_spec,
)


def test_families_are_reproducible_distinct_and_inside_the_box():
    choosing, again, held_out = chemostat_family(10, 0), chemostat_family(10, 0), \
        chemostat_family(5, 1)
    assert choosing == again and len(choosing) == 10 and len(held_out) == 5
    assert not set(choosing) & set(held_out)
    assert not {tuple(m.values()) for m in choosing.values()} & \
        {tuple(m.values()) for m in held_out.values()}
    for options in {**choosing, **held_out}.values():
        p = ChemostatParameters(**options)
        for name in ("mu_max", "k_s", "yield_", "feed"):
            lo, hi = CHEMOSTAT_FAMILY_BOX[name]
            assert lo <= getattr(p, name) <= hi
        lo, hi = CHEMOSTAT_FAMILY_BOX["d_hi_of_washout"]
        assert lo - 1e-5 <= p.d_hi / p.washout_dilution <= hi + 1e-5


@pytest.mark.parametrize("member", ["chemostat_0_0", "chemostat_0_4", "chemostat_1_2"])
def test_the_reference_is_the_best_constant_input_on_the_plant(member):
    options = {**chemostat_family(10, 0), **chemostat_family(5, 1)}[member]
    spec = chemostat_spec(**options)
    p = ChemostatParameters(**options)
    grid = np.linspace(p.d_lo, p.d_hi, 61)
    x0 = jnp.asarray(spec.excitation_x0)

    @jax.jit
    def productivity(d):  # held 150 time units, the last 50 scored
        y = simulate(spec.plant, x0, jnp.full((1500, 1), d))[1][:, 0]
        return d * jnp.mean(y[1000:])

    values = np.asarray(jax.lax.map(productivity, jnp.asarray(grid)))
    best = spec.references["best_constant"]
    assert best == pytest.approx(p.best_constant_productivity())
    assert values.max() <= best * (1 + 1e-6)          # no constant input does better
    assert values.max() == pytest.approx(best, rel=2e-3)  # the grid's best comes close
    assert abs(grid[values.argmax()] - p.best_constant_dilution()) <= grid[1] - grid[0]


def test_the_built_in_chemostat_is_the_default_member():
    spec = chemostat_spec()
    assert spec.initial_states[0] == (0.5, 9.0) and spec.state_hi == (5.0, 9.0)
    # mu_max (1 - sqrt(K / (K + S_f))) = 1 - sqrt(0.5 / 10.5)
    assert ChemostatParameters().best_constant_dilution() == pytest.approx(
        1 - np.sqrt(0.5 / 10.5))
    assert chemostat_spec(feed_input=True).references == {}
    assert spec.reference_metric == "value"  # a productivity, not the mean of X
    import dataclasses

    with pytest.raises(ValueError, match="reference_metric must be"):
        dataclasses.replace(spec, reference_metric="mean_x")


@pytest.mark.parametrize("options, message", [
    ({"mu_max": -1.0}, "mu_max"), ({"d_lo": 0.5, "d_hi": 0.4}, "d_lo must be < d_hi"),
    ({"k_s": float("nan")}, "k_s")])
def test_bad_chemostat_parameters_name_themselves(options, message):
    with pytest.raises(ValueError, match=message):
        chemostat_spec(**options)


def test_bad_family_arguments_name_themselves():
    with pytest.raises(ValueError, match="n_members"):
        chemostat_family(0, 0)
    with pytest.raises(ValueError, match="unknown parameter"):
        chemostat_family(3, 0, {"mu": (1, 2)})
    with pytest.raises(ValueError, match="box.feed"):
        chemostat_family(3, 0, {"feed": (5.0, float("inf"))})


TINY_FAMILY_STUDY = {
    "name": "tiny_family",
    "plant": {"name": "chemostat"},
    "cost": {"factory": "jaxmpc.plants.chemostat:productivity_cost"},
    "excitation": {"n_samples": 2000, "max_duration": 30},
    "features": {"horizon": 20},
    "surrogate": {"kind": "forest", "forest": {"n_estimators": 4, "max_leaf_nodes": 100}},
    "controller": {"search": {"n_iterations": 5}},
    "study": {"data_seeds": [0, 1], "n_random_states": 0, "t_final": 6.0,
              "windows": [[3.0, 6.0]], "metric": "value", "reference": "best_constant",
              "variants": {"defaults": {}},
              # The choosing members' seed: family seeds above 2 are for outside checks.
              "family": {"kind": "chemostat", "n_members": 2, "seed": 0}},
}


@pytest.mark.slow  # four pipeline runs: keeps the default suite under 10 min
def test_a_study_over_a_family_reports_each_member_against_its_own_reference(tmp_path):
    from jaxmpc.config import config_from_dict
    from jaxmpc.study import study

    config = config_from_dict(TINY_FAMILY_STUDY)
    summary = study(config, tmp_path / "family", plots=False, progress=False)
    members = chemostat_family(2, 0)
    family = summary["family"]
    assert family["members"] == members
    result = family["summary"]["defaults"]
    assert set(result["members"]) == set(members)
    for member, options in members.items():
        variant = summary["variants"][f"defaults | {member}"]
        reference = ChemostatParameters(**options).best_constant_productivity()
        assert variant["references"]["best_constant"] == pytest.approx(reference)
        runs = [s["mean"][summary["headline"]] / reference for s in variant["seeds"]]
        assert result["members"][member]["runs"] == pytest.approx(runs)
        assert result["members"][member]["worst_seed"] == pytest.approx(min(runs))
    over = result["over_family"]
    assert over["n_members"] == 2 and over["n_runs"] == 4
    assert over["worst_run"] == min(min(m["runs"]) for m in result["members"].values())
    assert "over the family" in (tmp_path / "family" / "study.md").read_text()


def test_a_family_of_another_plant_or_a_clashing_variant_is_refused():
    from jaxmpc.config import config_from_dict
    from jaxmpc.study_family import family_config

    cstr = {**TINY_FAMILY_STUDY, "plant": {"name": "cstr"}, "cost": {}}
    with pytest.raises(ValueError, match="study.family.kind"):
        family_config(config_from_dict(cstr))
    clash = {**TINY_FAMILY_STUDY, "study": {**TINY_FAMILY_STUDY["study"], "variants": {
        "fast": {"plant.options.mu_max": 1.0}}}}
    with pytest.raises(ValueError, match="which the family's members set"):
        family_config(config_from_dict(clash))
    from jaxmpc.study import study_setups

    mean_y = {**TINY_FAMILY_STUDY, "study": {**TINY_FAMILY_STUDY["study"], "metric": "mean_y"}}
    with pytest.raises(ValueError, match="references measure 'value'"):
        study_setups(config_from_dict(mean_y))
    with pytest.raises(ValueError, match="family.kind"):
        config_from_dict({**TINY_FAMILY_STUDY, "study": {
            **TINY_FAMILY_STUDY["study"], "family": {"kind": "tank"}}})
