"""Save and load a trained controller of any JAX method to one ``.npz`` file.

The file holds a JSON header (format name and version, library version, the method, its
settings, the box, ``n_y``) and the learned arrays:

* cost identification: the surrogate kind and its arrays, as its registered
  [`SurrogateKind`][jaxmpc.surrogates.base.SurrogateKind] names them (a user's own surrogate, once
  registered, saves and loads the same way);
* learned dynamics: the NARX settings and one MLP ensemble per output channel
  (``channel<i>/...``), with the cost as its reference (``[cost]``);
* a known model: its settings, the model's plant reference and the cost's.

A controller that holds a cost or a model function is saved with their references
(``cost=``, ``model=``: the config's [`CostRef`][jaxmpc.registry.CostRef] and
[`PlantRef`][jaxmpc.registry.PlantRef]), from which loading rebuilds them. Loading checks the
format, the version, every header field and every array's shape against the header, and
rebuilds a controller whose decisions are bit-for-bit those of the saved one.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from jaxmpc._version import __version__
from jaxmpc.atomic import (  # noqa: F401  (the atomic writers, re-exported)
    atomic_folder,
    replace_folder,
    save_figure,
    sweep_stale,
    write_atomic,
    write_bytes_atomic,
    write_text_atomic,
)
from jaxmpc.loaders import read_npz
from jaxmpc.controller import Controller, ControllerSettings, make_controller
from jaxmpc.learned_dynamics import (
    LearnedDynamicsController,
    NarxSettings,
    make_learned_dynamics_controller,
)
from jaxmpc.model_controller import (
    ModelController,
    ModelControllerSettings,
    make_model_controller,
)
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.planner import make_planner
from jaxmpc.registry import CostRef, PlantRef
from jaxmpc.surrogates import get_surrogate, kind_of
from jaxmpc.migrations import (
    CONTROLLER_FORMAT_VERSION,
    CONTROLLER_READS,
    upgrade_controller_header,
)
from jaxmpc.table_builder import build_from_table

FORMAT = "jaxmpc-controller"
FORMAT_VERSION = CONTROLLER_FORMAT_VERSION


def _planning(controller) -> dict:
    planner = controller.planner
    return {"profile": dataclasses.asdict(planner.profile),
            "search": dataclasses.asdict(planner.search),
            "move_penalty": planner.move_penalty}


def _reference(ref, name: str, controller) -> dict:
    if ref is None:
        raise ValueError(f"{name}: a {type(controller).__name__} holds a function that is "
                         f"saved by its reference; pass {name}= (the config's "
                         f"[{'cost' if name == 'cost' else 'plant'}] reference)")
    return dataclasses.asdict(ref)


def save_controller(path: str | Path, controller, params, cost: CostRef | None = None,
                    model: PlantRef | None = None, base_dir: str | Path = ".") -> None:
    """Write ``controller`` and its ``params`` to ``path`` (``.npz``), atomically (a
    temporary file in the same folder, renamed into place once complete). ``cost`` and
    ``model``: the references a learned-dynamics or model controller's cost and model are
    rebuilt from (relative factory paths start at ``base_dir``).

    Raises:
        ValueError: parameters that do not fit the controller, a missing reference, or a
            controller of no saved method.
    """
    controller.check_params(params)
    arrays, common = {}, {"u_lo": controller.u_lo.tolist(), "u_hi": controller.u_hi.tolist(),
                          "n_y": controller.n_y}
    if isinstance(controller, Controller):
        kind = kind_of(params)
        arrays, static = kind.to_arrays(params)
        body = {"method": "cost_identification", "surrogate": kind.name, "static": static,
                "settings": dataclasses.asdict(controller.settings)}
    elif isinstance(controller, LearnedDynamicsController):
        mlp = get_surrogate("mlp")
        statics = []
        for i, channel in enumerate(params):
            channel_arrays, static = mlp.to_arrays(channel)
            arrays.update({f"channel{i}/{k}": v for k, v in channel_arrays.items()})
            statics.append(static)
        body = {"method": "learned_dynamics", "static": statics,
                "narx": dataclasses.asdict(controller.narx), "planning": _planning(controller),
                "cost": _reference(cost, "cost", controller)}
    elif isinstance(controller, ModelController):
        body = {"method": "model", "settings": dataclasses.asdict(controller.settings),
                "model": _reference(model, "model", controller),
                "cost": _reference(cost, "cost", controller)}
    else:
        raise ValueError(f"controller: no saved form for a {type(controller).__name__}")
    if "cost" in body:
        body["base_dir"] = str(Path(base_dir).resolve())
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "jaxmpc_version": __version__,
        **body, **common,
        "shapes": {k: list(v.shape) for k, v in arrays.items()},
        "dtypes": {k: str(v.dtype) for k, v in arrays.items()},
    }
    write_atomic(path, lambda out: np.savez(
        out, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays))


def _settings_from(header: dict, where: str) -> ControllerSettings:
    """The header's controller settings, built and checked as a config's ``[controller]``
    is ([`jaxmpc.table_builder.build_from_table`][jaxmpc.table_builder.build_from_table])."""
    settings = header.get("settings")
    try:
        return build_from_table(ControllerSettings, settings, "controller")
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: bad controller settings in the header ({err}): "
                         f"{settings!r}") from err


def load_controller(path: str | Path) -> tuple[Controller, object]:
    """Read a file written by [`save_controller`][jaxmpc.persistence.save_controller]; returns ``(controller, params)``.

    Raises:
        ValueError: a missing, truncated or foreign file, another format version, a malformed
            header field (named), or arrays whose shapes or dtypes differ from the header.
    """
    path = Path(path)
    arrays = read_npz(path, "controller")  # sizes checked from the headers, no pickle
    if "__header__" not in arrays:
        raise ValueError(f"{path.name} is not a jaxmpc controller file (no header)")
    try:
        header = json.loads(bytes(arrays.pop("__header__")).decode())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path.name} is truncated or not a jaxmpc controller file: "
                         f"{err}") from err
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path.name} is not a jaxmpc controller file (format "
                         f"{header.get('format') if isinstance(header, dict) else header!r})")
    if header.get("format_version") not in CONTROLLER_READS:
        raise ValueError(f"{path.name} has format version {header.get('format_version')!r}; "
                         f"this jaxmpc reads versions {list(CONTROLLER_READS)}")
    header = upgrade_controller_header(header)
    shapes, dtypes = header.get("shapes"), header.get("dtypes")
    if not (isinstance(shapes, dict) and isinstance(dtypes, dict) and set(shapes) == set(dtypes)):
        raise ValueError(f"{path.name}: header 'shapes' and 'dtypes' must be tables of the "
                         f"same arrays; got {shapes!r}, {dtypes!r}")
    for name, shape in shapes.items():
        if name not in arrays:
            raise ValueError(f"{path.name}: array {name!r} is missing")
        if list(arrays[name].shape) != shape or str(arrays[name].dtype) != dtypes[name]:
            raise ValueError(f"{path.name}: array {name!r} has shape {arrays[name].shape} "
                             f"and dtype {arrays[name].dtype}; the header says {shape}, "
                             f"{dtypes[name]}")
    method = header.get("method")
    loaders = {"cost_identification": _cost_identification, "learned_dynamics": _narx,
               "model": _model}
    if method not in loaders:
        raise ValueError(f"{path.name}: header 'method' must be one of {sorted(loaders)}; "
                         f"got {method!r}")
    try:
        n_y = header.get("n_y")
        if isinstance(n_y, bool) or not isinstance(n_y, int):
            raise ValueError(f"header 'n_y' must be an integer; got {n_y!r}")
        controller, params = loaders[method](header, arrays, path.name)
        controller.check_params(params)
    except (TypeError, KeyError, AttributeError) as err:
        raise ValueError(f"{path.name}: malformed controller file ({err!r})") from err
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from err
    return controller, params


def _cost_identification(header: dict, arrays: dict, name: str):
    settings = _settings_from(header, name)
    kind_name = header.get("surrogate")
    if not isinstance(kind_name, str):
        raise ValueError(f"header 'surrogate' must be a kind name; got {kind_name!r}")
    kind = get_surrogate(kind_name)
    params = kind.from_arrays(arrays, header.get("static"))
    return make_controller(settings, kind.predict, header.get("u_lo"), header.get("u_hi"),
                           header["n_y"]), params


def _built(cls, table, where: str):
    """``cls`` from a header table, checked as a config section is."""
    try:
        return build_from_table(cls, table, where)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bad {where} in the header ({err}): {table!r}") from err


def _cost(header: dict, horizon: int, n_u: int):
    ref = _built(CostRef, header.get("cost"), "cost")
    return ref.build(horizon, header["n_y"], n_u, header.get("base_dir", "."))


def _narx(header: dict, arrays: dict, name: str):
    planning = header.get("planning")
    if not isinstance(planning, dict):
        raise ValueError(f"header 'planning' must be a table; got {planning!r}")
    profile = _built(InputProfile, planning.get("profile"), "profile")
    search = _built(Search, planning.get("search"), "search")
    planner = make_planner(profile, search, header.get("u_lo"), header.get("u_hi"),
                           planning.get("move_penalty", 0.0))
    narx = _built(NarxSettings, header.get("narx"), "narx")
    statics = header.get("static")
    if not isinstance(statics, list) or len(statics) != header["n_y"]:
        raise ValueError(f"header 'static' must list one ensemble per output; got {statics!r}")
    mlp = get_surrogate("mlp")
    params = tuple(mlp.from_arrays({k.partition("/")[2]: v for k, v in arrays.items()
                                    if k.startswith(f"channel{i}/")}, static)
                   for i, static in enumerate(statics))
    cost = _cost(header, profile.horizon, planner.n_u)
    return make_learned_dynamics_controller(narx, planner, cost, header["n_y"]), params


def _model(header: dict, arrays: dict, name: str):
    settings = _built(ModelControllerSettings, header.get("settings"), "settings")
    model = _built(PlantRef, header.get("model"), "model").build(header.get("base_dir", "."))
    plant = model.plant
    cost = _cost(header, settings.horizon, plant.n_u)
    return make_model_controller(settings, plant, cost), None
