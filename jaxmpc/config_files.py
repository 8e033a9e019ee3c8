"""Config files: the built-in settings, a file's ``base`` chain, and the paths a file names.

Only the standard library is imported here, so that ``jaxmpc list`` and the checks of the
command line answer before any numerical library loads.

A config file may start from another, ``base = "other.toml"`` (a file beside it) or
``base = "NAME"`` (a built-in setting): the base is read first and the file's keys are laid
over it ([`merge`][jaxmpc.config_files.merge]). A relative path a file names (``plant.factory = "plant.py:make"``,
``cost.factory``, the same keys in ``[study.variants]``) is taken from **that** file's
folder, not from the folder of the file that named it as a base, and the table read holds
the absolute path it used.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

from jaxmpc.loaders import read_toml

__all__ = ["BUILTIN_DIR", "MAX_BASE_CHAIN", "builtin_settings", "describe", "config_path",
           "merge", "read_config_table", "config_chain", "without_replaced_kind",
           "absolute_factory", "factory_files", "REPLACED_TABLES"]

#: The folder of the built-in settings: package data in an installed wheel, the checkout's
#: ``configs/`` in an editable install (the same files).
_PACKAGED = Path(__file__).resolve().parent / "configs"
BUILTIN_DIR = _PACKAGED if _PACKAGED.is_dir() else Path(__file__).resolve().parent.parent / "configs"

#: The longest ``base`` chain read (a longer one is an error naming the file, not a
#: ``RecursionError``).
MAX_BASE_CHAIN = 32

#: A table an override replaces whole instead of merging into: a study's variants are a set
#: of named runs, so that an override file names exactly the runs its study made.
REPLACED_TABLES = (("study", "variants"),)

#: The keys that name a factory, whose relative file paths start at the naming file's folder.
_FACTORY_KEYS = ("plant.factory", "cost.factory")


def builtin_settings() -> dict[str, Path]:
    """``{name: path}`` of the built-in settings (``jaxmpc run NAME``, ``jaxmpc list``)."""
    return {path.stem: path for path in sorted(BUILTIN_DIR.glob("*.toml"))}


def describe(path: str | Path) -> str:
    """A config file's one-sentence summary: the first sentence of its leading comment block
    (the comment lines up to the first blank comment line or the first key, joined)."""
    lines = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("#").strip()
        if not text:
            if lines:
                break
            continue
        lines.append(text)
    summary = " ".join(lines)
    end = re.search(r"(?<!\be\.g)(?<!\bi\.e)\.\s+(?=[A-Z])", summary)  # a sentence's end
    return summary[:end.start() + 1] if end else summary


def config_path(name_or_path: str | Path) -> Path:
    """The file of ``name_or_path``: an existing path, else a built-in setting's name
    (``"paper_dof2"``); ``ValueError`` naming both when it is neither."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    builtin = builtin_settings()
    if str(name_or_path) in builtin:
        return builtin[str(name_or_path)]
    raise ValueError(f"config file not found: {str(name_or_path)!r}, and no built-in setting of "
                     f"that name (built-in: {', '.join(builtin)}; `jaxmpc list`)")


def merge(base: dict, override: dict, path: tuple = ()) -> dict:
    """``override`` laid over ``base``: tables merge key by key (except
    `REPLACED_TABLES`), any other value replaces the base's."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        here = path + (key,)
        if (isinstance(value, dict) and isinstance(merged.get(key), dict)
                and here not in REPLACED_TABLES):
            merged[key] = merge(merged[key], value, here)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def absolute_factory(reference, folder: Path):
    """A factory string ``"file.py:function"`` with a relative file made absolute from
    ``folder``; any other value (a module path, an absolute file, not a string) as it is."""
    if not isinstance(reference, str) or reference.count(":") != 1:
        return reference
    module, _, attribute = reference.partition(":")
    if not module.endswith(".py") or Path(module).is_absolute():
        return reference
    return f"{(folder / module).resolve()}:{attribute}"


def factory_files(table: dict, folder: Path) -> list[Path]:
    """The factory files (``"file.py:function"``) a config table names in ``[plant]`` and
    ``[cost]``, absolute from ``folder``: inputs of the run, as its config files are."""
    files = []
    for dotted in _FACTORY_KEYS:
        name, key = dotted.split(".")
        section = table.get(name)
        reference = section.get(key) if isinstance(section, dict) else None
        module = reference.rpartition(":")[0] if isinstance(reference, str) else ""
        if module.endswith(".py"):
            files.append((folder / module).resolve())
    return files


def _absolute_paths(data: dict, folder: Path) -> dict:
    """``data`` (one file's table) with every relative factory file made absolute."""
    for dotted in _FACTORY_KEYS:
        section, key = dotted.split(".")
        table = data.get(section)
        if isinstance(table, dict) and key in table:
            table[key] = absolute_factory(table[key], folder)
    variants = data.get("study", {}).get("variants") if isinstance(data.get("study"),
                                                                   dict) else None
    for overrides in (variants or {}).values():
        if isinstance(overrides, dict):
            for dotted in _FACTORY_KEYS:
                if dotted in overrides:
                    overrides[dotted] = absolute_factory(overrides[dotted], folder)
    return data


def without_replaced_kind(base: dict, override: dict) -> dict:
    """``base`` without its ``[surrogate.<kind>]`` table when ``override`` names another kind:
    an override with ``[surrogate] kind = "mlp"`` of a forest setting starts from the MLP's
    defaults, not from a forest table the MLP could not read."""
    old, new = (t.get("surrogate", {}).get("kind") for t in (base, override))
    if new in (None, old) or old not in base.get("surrogate", {}):
        return base
    return {**base, "surrogate": {k: v for k, v in base["surrogate"].items() if k != old}}


def _base_of(path: Path, data: dict) -> Path | None:
    base = data.pop("base", None)
    if base is None:
        return None
    if not isinstance(base, str) or not base:
        raise ValueError(f"config {str(path)!r}: base must be a file name or a built-in "
                         f"setting's name; got {base!r}")
    base_path = path.parent / base
    if base_path.is_file():
        return base_path.resolve()
    if base not in builtin_settings():
        raise ValueError(f"config {str(path)!r}: base {base!r} is neither a file beside it "
                         f"nor a built-in setting ({', '.join(builtin_settings())})")
    return builtin_settings()[base].resolve()


def config_chain(path: str | Path) -> tuple[dict, list[Path]]:
    """The table of ``path`` with its ``base`` chain resolved, and the files read (``path``
    first). ``ValueError`` naming the file for an unreadable file, invalid TOML, an unknown
    base, a cycle or a chain longer than `MAX_BASE_CHAIN`."""
    tables, files = [], []
    current: Path | None = Path(path).resolve()
    while current is not None:
        if current in files:
            chain = " -> ".join(str(p) for p in files + [current])
            raise ValueError(f"config {str(files[0])!r}: its base chain is a cycle ({chain})")
        if len(files) == MAX_BASE_CHAIN:
            raise ValueError(f"config {str(files[0])!r}: its base chain is longer than "
                             f"{MAX_BASE_CHAIN} files (at {str(current)!r})")
        data = read_toml(current, "config")
        files.append(current)
        base = _base_of(current, data)
        tables.append(_absolute_paths(data, current.parent))
        current = base
    merged = tables[-1]
    for data in reversed(tables[:-1]):
        merged = merge(without_replaced_kind(merged, data), data)
    return merged, files


def read_config_table(path: str | Path) -> dict:
    """The TOML table of ``path`` with its ``base`` chain resolved ([`config_chain`][jaxmpc.config_files.config_chain])."""
    return config_chain(path)[0]
