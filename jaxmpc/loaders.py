"""One loader per kind of file the project reads: TOML (configs), NPZ (recordings and saved
controllers), JSON tables (study summaries). Every failure is a ``ValueError`` that names the
file and what is wrong with it, and sizes are checked against the file's own headers before
anything is read into memory.

No pickle is ever loaded (numpy's ``allow_pickle=False``), and an array of objects is refused
before it is read.
"""

from __future__ import annotations

import json
import tomllib
import zipfile
from pathlib import Path

__all__ = ["MAX_ARRAY_BYTES", "read_toml", "read_npz", "read_csv_columns", "read_json_table"]

#: The most bytes one NPZ file may unpack to (a recording or a controller claiming more is
#: refused from its headers, before anything is read).
MAX_ARRAY_BYTES = 4 * 1024 ** 3


def _existing(path: str | Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file not found: {str(path)!r}")
    return path


def read_toml(path: str | Path, what: str = "config") -> dict:
    """The table of the TOML file ``path``; ``ValueError`` naming it for a missing file, a
    file that is not UTF-8 or not valid TOML."""
    path = _existing(path, what)
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{what} {str(path)!r} is not valid TOML: {err}") from err
    except UnicodeDecodeError as err:
        raise ValueError(f"{what} {str(path)!r} is not UTF-8 text ({err.reason} at byte "
                         f"{err.start})") from err
    except OSError as err:
        raise ValueError(f"{what} {str(path)!r} cannot be read: {err}") from err


def _member_headers(archive: zipfile.ZipFile, path: Path, what: str) -> dict:
    """``{array name: (shape, dtype)}`` from the ``.npy`` headers of an open NPZ archive,
    refusing object arrays and sizes that disagree with the archive or exceed
    `MAX_ARRAY_BYTES`."""
    import numpy as np

    headers, total = {}, 0
    for info in archive.infolist():
        if not info.filename.endswith(".npy"):
            raise ValueError(f"{what} {str(path)!r}: member {info.filename!r} is not an array")
        name = info.filename[:-4]
        with archive.open(info) as member:
            try:
                version = np.lib.format.read_magic(member)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(member)
            except ValueError as err:
                raise ValueError(f"{what} {str(path)!r}: array {name!r} has a bad header "
                                 f"({err})") from err
        if dtype.hasobject:
            raise ValueError(f"{what} {str(path)!r}: array {name!r} holds Python objects "
                             f"(dtype {dtype}); only numeric arrays are read")
        n_bytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if n_bytes > info.file_size:
            raise ValueError(f"{what} {str(path)!r}: array {name!r} claims {n_bytes} bytes "
                             f"(shape {shape}, {dtype}) but its member holds "
                             f"{info.file_size}")
        total += n_bytes
        if total > MAX_ARRAY_BYTES:
            raise ValueError(f"{what} {str(path)!r} unpacks to more than "
                             f"{MAX_ARRAY_BYTES} bytes; not read")
        headers[name] = (shape, dtype)
    return headers


def read_npz(path: str | Path, what: str) -> dict:
    """``{name: array}`` of the NPZ file ``path``; ``ValueError`` naming ``what`` and the file
    for a missing file, a file that is not an NPZ archive (a ``.npy``, a pickle, text), an
    array of objects, a header that claims more than the archive holds or more than
    `MAX_ARRAY_BYTES`, or a truncated member."""
    import numpy as np

    path = _existing(path, what)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{what} {str(path)!r} is truncated or not an NPZ archive (a .npy, "
                         f"a pickle or another format?)")
    try:
        with zipfile.ZipFile(path) as archive:
            _member_headers(archive, path, what)
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except ValueError as err:
        if str(path) in str(err):
            raise
        raise ValueError(f"{what} {str(path)!r}: {err}") from err
    except (zipfile.BadZipFile, EOFError, OSError, KeyError) as err:
        raise ValueError(f"{what} {str(path)!r} is truncated or not an NPZ archive: "
                         f"{err}") from err


def read_csv_columns(path: str | Path, names, what: str) -> dict:
    """``{name: (T,) float array}`` of the named columns of the CSV file ``path`` (a header
    row, then one row per sample); ``ValueError`` naming ``what``, the file and, for a bad
    cell, its row and column: a file over `MAX_ARRAY_BYTES` (from its size, before
    reading), not UTF-8, without data rows, with a doubled or missing column, or a cell that
    is not a number."""
    import numpy as np

    path = _existing(path, what)
    if path.stat().st_size > MAX_ARRAY_BYTES:
        raise ValueError(f"{path.name}: {path.stat().st_size} bytes is more than the cap "
                         f"of {MAX_ARRAY_BYTES} for a CSV {what}")
    try:
        lines = path.read_bytes().decode("utf-8").strip().splitlines()
    except UnicodeDecodeError as err:
        raise ValueError(f"{path.name}: a CSV {what} must be UTF-8 text ({err.reason} at "
                         f"byte {err.start})") from err
    if len(lines) < 2:
        raise ValueError(f"{path.name}: needs a header row and at least one data row")
    header = [h.strip() for h in lines[0].split(",")]
    doubled = sorted({h for h in header if header.count(h) > 1})
    if doubled:
        raise ValueError(f"{path.name}: column name(s) {doubled} appear more than once in "
                         f"the header {header}")
    missing = [n for n in names if n not in header]
    if missing:
        raise ValueError(f"{path.name}: missing column(s) {missing}; header is {header}")
    index = {n: header.index(n) for n in names}
    columns = {n: np.empty(len(lines) - 1) for n in names}
    for row, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        for n, j in index.items():
            try:
                columns[n][row - 2] = float(cells[j])
            except (ValueError, IndexError):
                cell = cells[j] if j < len(cells) else ""
                raise ValueError(f"{path.name}: row {row}, column {n!r}: not a number: "
                                 f"{cell!r}") from None
    return columns


def read_json_table(path: str | Path, what: str, required: tuple[str, ...] = ()) -> dict:
    """The JSON object of the file ``path`` with every key of ``required``; ``ValueError``
    naming ``what`` and the file for a missing, unreadable or non-UTF-8 file, invalid JSON,
    a value that is not an object, or a missing key."""
    path = _existing(path, what)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ValueError(f"{what} {str(path)!r} is not UTF-8 text") from err
    except (OSError, ValueError) as err:
        raise ValueError(f"{what} {str(path)!r} is not a JSON file: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"{what} {str(path)!r} must hold a JSON object; it holds a "
                         f"{type(data).__name__}")
    missing = [key for key in required if key not in data]
    if missing:
        raise ValueError(f"{what} {str(path)!r} has no {', '.join(map(repr, missing))}: "
                         f"not a file of that kind")
    return data
