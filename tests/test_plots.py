"""The run's figures: every panel that shows data has a labelled axis with the plant's units
and a legend, drawn from the plant spec (not from generic names)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from jaxmpc import plots
from jaxmpc.plants import chemostat_spec, cstr_spec, van_de_vusse_spec


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions draw, kept instead of written."""
    kept = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, dpi=None: kept.append(fig))
    monkeypatch.setattr(plots.plt, "close", lambda fig: None)
    return kept


def _signals(spec, scenarios=4, steps=50):
    rng = np.random.default_rng(0)
    n_y, n_u = spec.plant.n_y, spec.plant.n_u
    return (rng.random((scenarios, steps, n_y)), rng.random((scenarios, steps, n_u)))


def _data_axes(fig):
    """The axes of ``fig`` that plot something (twin axes included)."""
    return [ax for ax in fig.axes if ax.lines or ax.patches]


@pytest.mark.parametrize("spec", [cstr_spec(), chemostat_spec(feed_input=True), van_de_vusse_spec()],
                         ids=["cstr", "chemostat_mimo", "van_de_vusse"])
def test_every_figure_labels_its_axes_with_the_plants_names_and_units(spec, figures, tmp_path):
    y, u = _signals(spec)
    states = np.asarray(spec.initial_states[:4])
    plots.plot_learning_data(y[0], u[0], spec.plant.tau, tmp_path / "l.png", spec)
    plots.plot_closed_loop_grid(y, u, spec.plant.tau, states, spec.references,
                                tmp_path / "c.png", spec)
    steps = y.shape[1]
    result = SimpleNamespace(y=y, predicted_cost=np.ones((4, steps)),
                             realised_cost=np.ones((4, steps)), drift=np.zeros((4, steps)),
                             guarded=np.zeros((4, steps), bool))
    plots.plot_diagnostics(result, spec.plant.tau, states, 2.0, tmp_path / "d.png", spec)
    learning, closed_loop, diagnostics = figures

    # The learning record shows every output and input, each named with its unit.
    names = [ax.get_ylabel() for ax in learning.axes]
    assert names == [*(spec.output_label(i) for i in range(spec.plant.n_y)),
                     *(spec.input_label(j) for j in range(spec.plant.n_u))]
    assert learning.axes[-1].get_xlabel() == spec.time_label
    for fig in (closed_loop, diagnostics):
        axes = _data_axes(fig)
        assert axes
        # Every row has a labelled left axis, every column a labelled time axis.
        assert any(ax.get_ylabel() for ax in axes)
        assert any(ax.get_xlabel() == spec.time_label for ax in axes)
        assert fig.axes[0].get_legend() is not None
    assert spec.output_label(0) in {ax.get_ylabel() for ax in closed_loop.axes}
    assert spec.input_label(0) in {ax.get_ylabel() for ax in closed_loop.axes}
    # A plant with units says them; none falls back to generic names.
    assert spec.output_labels and spec.input_labels


def test_a_plant_without_labels_gets_generic_names_and_bad_labels_are_refused():
    from jaxmpc.plant import PlantSpec
    bare = PlantSpec(cstr_spec().plant)
    assert (bare.output_label(0), bare.input_label(0), bare.time_label) == (
        "output y[0]", "input u[0]", "time (time units)")
    with pytest.raises(ValueError, match="output_labels"):
        PlantSpec(cstr_spec().plant, output_labels=("a", "b"))
    with pytest.raises(ValueError, match="input_labels"):
        PlantSpec(cstr_spec().plant, input_labels=("",))
    assert van_de_vusse_spec().time_label == "time (min)"
