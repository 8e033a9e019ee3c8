"""Save and load a trained controller (settings, input box, surrogate) to one ``.npz`` file.

The file holds a JSON header (format name and version, library version, surrogate kind,
controller settings, box, ``n_y``) and the surrogate's arrays, as its registered
:class:`~jaxmpc.surrogates.base.SurrogateKind` names them. Loading checks the format, the
version, every header field and every array's shape against the header, and rebuilds a
controller whose predictions are bit-for-bit those of the saved one. A user's own surrogate,
once registered, saves and loads the same way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from jaxmpc._version import __version__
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


#: Temporaries are named ``.<name>.tmp-<pid>-<random>`` beside their target: a sweep removes
#: those whose process is gone (killed mid-write), never a live writer's.
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)-[\w]+(\.old)?$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale(path: str | Path) -> list[Path]:
    """Remove the temporaries of ``path`` (a file or folder about to be written) that a
    killed writer left beside it; returns what was removed."""
    path = Path(path)
    removed = []
    if not path.parent.is_dir():
        return removed
    for entry in path.parent.iterdir():
        match = _TEMPORARY.match(entry.name)
        if match and match["name"] == path.name and not _alive(int(match["pid"])):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
            removed.append(entry)
    return removed


def _temporary_prefix(path: Path) -> str:
    return f".{path.name}.tmp-{os.getpid()}-"


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``); ``False``
    where the system has no such call."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    errno = ctypes.get_errno()
    if errno in (38, 22, 95):  # ENOSYS, EINVAL, EOPNOTSUPP: not on this system or filesystem
        return False
    raise OSError(errno, os.strerror(errno), str(b))


def replace_folder(temporary: Path, final: Path) -> None:
    """Put the complete folder ``temporary`` at ``final``, replacing what was there. The swap
    is one atomic step where the system has one (Linux), so ``final`` is at every instant the
    old complete folder or the new one; the old one is then removed (a kill before that
    leaves it as a stale temporary, swept by the next write)."""
    if not final.exists():
        os.replace(temporary, final)
        return
    if _exchange(temporary, final):
        shutil.rmtree(temporary, ignore_errors=True)  # the old folder, now at temporary
        return
    old = final.with_name(f"{temporary.name}.old")
    os.replace(final, old)  # without an atomic swap: a moment with no folder at final
    os.replace(temporary, final)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_folder(final: str | Path):
    """Write a folder atomically: yields a fresh temporary folder beside ``final``; when the
    block completes it replaces ``final`` whole (:func:`replace_folder`), when it fails it
    is removed. A killed writer leaves ``final`` as it was; its temporary is swept by the
    next write (:func:`sweep_stale`)."""
    final = Path(final)
    final.resolve().parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(final)
    temporary = Path(tempfile.mkdtemp(prefix=_temporary_prefix(final),
                                      dir=final.resolve().parent))
    try:
        yield temporary
        replace_folder(temporary, final)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def write_atomic(path: str | Path, write) -> None:
    """Write the file ``path`` through ``write(handle)`` (binary) on a fresh temporary file
    beside it and a rename, so that a failed or killed write never leaves a file that looks
    complete, and what was there before stays until the new one is whole. The temporary is
    removed when ``write`` fails, and a killed writer's by the next write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path))
    try:
        with os.fdopen(handle, "wb") as out:
            write(out)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, lambda out: out.write(data))


def save_figure(figure, path: str | Path, dpi: int = 110) -> None:
    """Save a matplotlib ``figure`` as a PNG at ``path`` atomically (:func:`write_atomic`)."""
    import io

    image = io.BytesIO()
    figure.savefig(image, format="png", dpi=dpi)
    write_bytes_atomic(path, image.getvalue())


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`write_atomic`)."""
    write_bytes_atomic(path, text.encode())
