from pathlib import Path

import pytest

from jaxmpc.config import ExperimentConfig, config_from_dict, load_config

CONFIGS = sorted((Path(__file__).resolve().parent.parent / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_validate(path):
    config = load_config(path)
    assert config.name == path.stem
    assert len(config.closed_loop.initial_states) == 9


def test_paper_settings():
    a, b = load_config(CONFIGS[0].parent / "paper_dof2.toml"), load_config(
        CONFIGS[0].parent / "paper_dof4.toml")
    assert (a.controller.knots, a.controller.n_starts, a.controller.n_iterations) == ((0, 10), 1, 30)
    assert (b.controller.knots, b.controller.n_starts, b.controller.n_iterations) == (
        (0, 5, 10, 20), 3, 50)
    assert a.learning.alpha == 0.0 and a.surrogate.max_leaf_nodes == 1200


@pytest.mark.parametrize(
    "data, message",
    [
        ({"learning": {"horizon": 100, "horizn": 3}}, r"unknown key\(s\) \['horizn'\] in \[learning\]"),
        ({"plantt": {}}, r"unknown key\(s\) \['plantt'\]"),
        ({"learning": {"n_moments": 0}}, "learning.n_moments"),
        ({"learning": {"horizon": "100"}}, "learning.horizon must be an integer"),
        ({"controller": {"knots": [0, 200]}}, "knots must lie inside the horizon"),
        ({"controller": {"knots": [0, 10, 5]}}, "strictly increasing"),
        ({"plant": {"integrator": "euler"}}, "plant.integrator"),
        ({"surrogate": {"kind": "svm"}}, "surrogate.kind"),
        ({"closed_loop": {"t_final": -1.0}}, "closed_loop.t_final"),
        ({"learning": {"test_fraction": 1.5}}, "learning.test_fraction"),
        ({"learning": {"n_subwindows": 3}}, "n_subwindows"),
        ({"controller": {"profile": "spline"}}, "profile"),
        ({"excitation": {"bound_probability": 2.0}}, "excitation.bound_probability"),
        ({"iterate": {"rounds": -1}}, "iterate.rounds"),
        ({"iterate": {"state_lo": [0.0, 0.0], "state_hi": [1.0]}}, "iterate.state_lo"),
    ],
)
def test_bad_configs_name_the_key(data, message):
    with pytest.raises(ValueError, match=message):
        config_from_dict(data)


def test_defaults_and_missing_file(tmp_path):
    assert config_from_dict({}) == ExperimentConfig()
    with pytest.raises(ValueError, match="not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[learning\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(bad)
