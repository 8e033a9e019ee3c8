"""Save and load a trained controller (settings, input box, surrogate) to one ``.npz`` file.

The file holds a JSON header (format name and version, library version, surrogate kind,
controller settings, box, ``n_y``) and the surrogate's arrays, as its registered
:class:`~jaxmpc.surrogates.base.SurrogateKind` names them. Loading checks the format, the
version, every header field and every array's shape against the header, and rebuilds a
controller whose predictions are bit-for-bit those of the saved one. A user's own surrogate,
once registered, saves and loads the same way.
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
from jaxmpc.surrogates import get_surrogate, kind_of
from jaxmpc.tables import build_from_table

FORMAT = "jaxmpc-controller"
FORMAT_VERSION = 3  # 3: settings as features / profile / search; surrogate kinds by name


def save_controller(path: str | Path, controller: Controller, params) -> None:
    """Write ``controller`` and its surrogate ``params`` to ``path`` (``.npz``), atomically
    (a temporary file in the same folder, renamed into place once complete)."""
    controller.check_params(params)
    kind = kind_of(params)
    arrays, static = kind.to_arrays(params)
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "jaxmpc_version": __version__,
        "surrogate": kind.name, "static": static,
        "settings": dataclasses.asdict(controller.settings),
        "u_lo": controller.u_lo.tolist(), "u_hi": controller.u_hi.tolist(),
        "n_y": controller.n_y,
        "shapes": {k: list(v.shape) for k, v in arrays.items()},
        "dtypes": {k: str(v.dtype) for k, v in arrays.items()},
    }
    write_atomic(path, lambda out: np.savez(
        out, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays))


def _settings_from(header: dict, where: str) -> ControllerSettings:
    """The header's controller settings, built and checked as a config's ``[controller]``
    is (:func:`jaxmpc.tables.build_from_table`)."""
    settings = header.get("settings")
    try:
        return build_from_table(ControllerSettings, settings, "controller")
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: bad controller settings in the header ({err}): "
                         f"{settings!r}") from err


def load_controller(path: str | Path) -> tuple[Controller, object]:
    """Read a file written by :func:`save_controller`; returns ``(controller, params)``.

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
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path.name} has format version {header.get('format_version')!r}; "
                         f"this jaxmpc reads version {FORMAT_VERSION}")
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
    settings = _settings_from(header, path.name)
    kind_name = header.get("surrogate")
    if not isinstance(kind_name, str):
        raise ValueError(f"{path.name}: header 'surrogate' must be a kind name; "
                         f"got {kind_name!r}")
    try:
        kind = get_surrogate(kind_name)
        params = kind.from_arrays(arrays, header.get("static"))
        n_y = header.get("n_y")
        if isinstance(n_y, bool) or not isinstance(n_y, int):
            raise ValueError(f"header 'n_y' must be an integer; got {n_y!r}")
        controller = make_controller(settings, kind.predict, header.get("u_lo"),
                                     header.get("u_hi"), n_y)
        controller.check_params(params)
    except (TypeError, KeyError, AttributeError) as err:
        raise ValueError(f"{path.name}: malformed controller file ({err!r})") from err
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from err
    return controller, params
