"""Save and load a trained controller (settings, input box, surrogate) to one ``.npz`` file.

The file holds a JSON header (format name and version, library version, surrogate kind,
controller settings, box, ``n_y``) and the surrogate's arrays. Loading checks the format, the
version and every array's shape against the header, and rebuilds a controller whose
predictions are bit-for-bit those of the saved one.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxmpc.controller import Controller, ControllerSettings, make_controller
from jaxmpc.surrogates.forest import ForestParams, forest_predict
from jaxmpc.surrogates.mlp import MLPParams, check_mlp_params, mlp_predict

FORMAT = "jaxmpc-controller"
FORMAT_VERSION = 2  # 2: forest node records of two int32 (siblings adjacent)


def _arrays_of(params) -> tuple[str, dict, dict]:
    if isinstance(params, ForestParams):
        arrays = {f: np.asarray(getattr(params, f))
                  for f in ("centers", "nodes", "roots", "value", "spread_weight")}
        return "forest", arrays, {"depth": params.depth}
    if isinstance(params, MLPParams):
        arrays = {f: np.asarray(getattr(params, f))
                  for f in ("x_mean", "x_std", "y_mean", "y_std", "spread_weight")}
        for layer, leaves in params.weights.items():
            for leaf, value in leaves.items():
                arrays[f"weights/{layer}/{leaf}"] = np.asarray(value)
        return "mlp", arrays, {"widths": list(params.widths), "activation": params.activation}
    raise ValueError(f"cannot save surrogate parameters of type {type(params).__name__}")


def save_controller(path: str | Path, controller: Controller, params) -> None:
    """Write ``controller`` and its surrogate ``params`` to ``path`` (``.npz``)."""
    from jaxmpc import __version__

    controller.check_params(params)
    kind, arrays, static = _arrays_of(params)
    settings = dataclasses.asdict(controller.settings)
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "jaxmpc_version": __version__,
        "surrogate": kind, "static": static, "settings": settings,
        "u_lo": controller.u_lo.tolist(), "u_hi": controller.u_hi.tolist(),
        "n_y": controller.n_y,
        "shapes": {k: list(v.shape) for k, v in arrays.items()},
        "dtypes": {k: str(v.dtype) for k, v in arrays.items()},
    }
    with open(path, "wb") as handle:
        np.savez(handle, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8),
                 **arrays)


def load_controller(path: str | Path) -> tuple[Controller, object]:
    """Read a file written by :func:`save_controller`; returns ``(controller, params)``.

    Raises:
        ValueError: a missing, truncated or foreign file, another format version, or arrays
            whose shapes or dtypes differ from the header.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"controller file not found: {str(path)!r}")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "__header__" not in data.files:
                raise ValueError(f"{path.name} is not a jaxmpc controller file (no header)")
            header = json.loads(bytes(data["__header__"]).decode())
            arrays = {k: data[k] for k in data.files if k != "__header__"}
    except (zipfile.BadZipFile, EOFError, OSError, json.JSONDecodeError, UnicodeDecodeError,
            KeyError) as err:
        raise ValueError(f"{path.name} is truncated or not a jaxmpc controller file: "
                         f"{err}") from err
    if header.get("format") != FORMAT:
        raise ValueError(f"{path.name} is not a jaxmpc controller file "
                         f"(format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path.name} has format version {header.get('format_version')!r}; "
                         f"this jaxmpc reads version {FORMAT_VERSION}")
    for name, shape in header["shapes"].items():
        if name not in arrays:
            raise ValueError(f"{path.name}: array {name!r} is missing")
        if list(arrays[name].shape) != shape or str(arrays[name].dtype) != \
                header["dtypes"][name]:
            raise ValueError(f"{path.name}: array {name!r} has shape {arrays[name].shape} "
                             f"and dtype {arrays[name].dtype}; the header says {shape}, "
                             f"{header['dtypes'][name]}")
    settings = header["settings"]
    settings["knots"] = tuple(settings["knots"])
    settings = ControllerSettings(**settings)
    if header["surrogate"] == "forest":
        params = ForestParams(*(jnp.asarray(arrays[f]) for f in
                                ("centers", "nodes", "roots", "value", "spread_weight")),
                              int(header["static"]["depth"]))
        predict = forest_predict
    elif header["surrogate"] == "mlp":
        weights: dict = {}
        for name, value in arrays.items():
            if name.startswith("weights/"):
                _, layer, leaf = name.split("/")
                weights.setdefault(layer, {})[leaf] = jnp.asarray(value)
        params = MLPParams(weights, *(jnp.asarray(arrays[f]) for f in
                                      ("x_mean", "x_std", "y_mean", "y_std", "spread_weight")),
                           tuple(header["static"]["widths"]), header["static"]["activation"])
        check_mlp_params(params, params.n_features)
        predict = mlp_predict
    else:
        raise ValueError(f"{path.name}: unknown surrogate kind {header['surrogate']!r}")
    controller = make_controller(settings, predict, header["u_lo"], header["u_hi"],
                                 header["n_y"])
    controller.check_params(params)
    return controller, params
