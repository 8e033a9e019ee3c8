"""Test helpers: the controller settings of a test in one flat call."""

from jaxmpc import ControllerSettings, InputProfile, MomentFeatures, Search

FEATURE_KEYS = ("n_moments", "smoothing", "n_subwindows")


def flat_settings(horizon=100, knots=None, profile="linear", move_penalty=0.0, **rest):
    """``ControllerSettings`` from the flat keywords of the tests (feature and search keys)."""
    features = MomentFeatures(horizon, **{k: rest.pop(k) for k in FEATURE_KEYS if k in rest})
    return ControllerSettings(features, InputProfile(horizon, knots, profile), Search(**rest),
                              move_penalty)
