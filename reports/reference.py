"""The docs' reference pages, generated: every config section and field from the library's
own dataclasses, and the command line from its parser.

A field's documentation is its entry in the ``Attributes:`` section of its dataclass's
docstring (Google style, which mkdocstrings renders too); a sentence starting with
``Constraint:`` goes to the constraint column. :func:`undocumented` lists the fields with no
entry, which a test keeps empty. ``python -m reports`` renders both pages.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import typing

from jaxmpc._checks import constraint_of
from jaxmpc.config import SECTIONS as CONFIG_SECTIONS
from jaxmpc.table_builder import strip_optional
from jaxmpc.controller import ControllerSettings
from jaxmpc.parameterisation import InputProfile
from jaxmpc.methods import METHODS
from jaxmpc.surrogates import SURROGATES

#: Fields the config fixes elsewhere (the profile's horizon is ``[features] horizon``, the
#: controller's feature map is ``[features]``): not keys of those tables.
INJECTED = {(InputProfile, "horizon"), (ControllerSettings, "features")}


def _sections() -> list[tuple[str, type]]:
    """``(table, dataclass)`` in the order a config reads."""
    order = []
    for key, cls in CONFIG_SECTIONS.items():
        order.append((key, cls))
        hints = typing.get_type_hints(cls)
        # A field that is itself a dataclass is a sub-table (``[iterate.check]``).
        order += [(f"{key}.{f.name}", strip_optional(hints[f.name]))
                  for f in dataclasses.fields(cls)
                  if dataclasses.is_dataclass(strip_optional(hints[f.name]))]
        if key == "learning":
            order.append(("controller", ControllerSettings))
            hints = typing.get_type_hints(ControllerSettings)
            for name in ("profile", "search"):
                order.append((f"controller.{name}", strip_optional(hints[name])))
            for name, method in METHODS.items():
                if method.settings is None:
                    continue
                order.append((f"controller.{name}", method.settings))
                hints = typing.get_type_hints(method.settings)
                order += [(f"controller.{name}.{f.name}", strip_optional(hints[f.name]))
                          for f in dataclasses.fields(method.settings)
                          if dataclasses.is_dataclass(strip_optional(hints[f.name]))]
            order += [(f"surrogate.{kind}", entry.settings)
                      for kind, entry in SURROGATES.items()]
    return order


def attribute_docs(cls) -> dict[str, str]:
    """``{field: text}`` from the ``Attributes:`` sections of ``cls`` and its bases."""
    docs = {}
    for klass in reversed(cls.__mro__):
        doc = inspect.cleandoc(klass.__doc__ or "")
        match = re.search(r"^Attributes:\n((?:[ ]{4}.*\n?|\n)+)", doc, flags=re.M)
        if not match:
            continue
        entries = re.split(r"^[ ]{4}(?=[A-Za-z_][\w, ]*:)", match[1], flags=re.M)
        for entry in entries:
            names, sep, text = entry.partition(":")
            if not sep:
                continue
            for name in names.split(","):
                docs[name.strip()] = " ".join(text.split())
    return docs


def _fields(cls):
    return [f for f in dataclasses.fields(cls) if f.init and (cls, f.name) not in INJECTED
            and not dataclasses.is_dataclass(strip_optional(typing.get_type_hints(cls)[f.name]))]


def undocumented() -> list[str]:
    """``section.key`` of every config field without documentation."""
    missing = []
    for table, cls in _sections():
        docs = attribute_docs(cls)
        missing += [f"{table}.{f.name}" for f in _fields(cls) if f.name not in docs]
    return missing


def _type(annotation) -> str:
    annotation = strip_optional(annotation)
    if typing.get_origin(annotation) is tuple:
        (item,) = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return f"list of {_type(item)}"
    return {dict: "table", float: "number", int: "integer", str: "string",
            bool: "boolean", typing.Any: "any"}.get(annotation, str(annotation))


def _default(field) -> str:
    if field.default is not dataclasses.MISSING:
        value = field.default
    elif field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
    else:
        return "(required)"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    if value is None:
        return "(none)"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return str(list(value)).replace("(", "[").replace(")", "]")
    if isinstance(value, dict):
        return "{" + ", ".join(f'"{k}" = {v}' for k, v in value.items()) + "}"
    return repr(value)


def markdown_cell(text: str) -> str:
    """Docstring text as a Markdown table cell: cross-references (``[`name`][jaxmpc.x.name]``)
    and literals as code."""
    text = re.sub(r"\[(`[^`]+`)\]\[[\w.]+\]", r"\1", text)
    text = text.replace("|", "\\|").replace("``", "`")
    # A placeholder such as <name> outside code would read as an HTML tag: shown as code.
    return re.sub(r"(?<!`)<(\w+)>(?!`)", r"`<\1>`", text)


def config_reference() -> str:
    """Markdown: one table per config section."""
    lines = ["Top-level keys: `name` (the run's name, a string; default `\"experiment\"`) "
             "and `base` (a file beside this one, or a built-in setting's name, whose keys "
             "this file overrides: tables merge key by key, `[study.variants]` is replaced "
             "whole)."]
    for table, cls in _sections():
        docs, hints = attribute_docs(cls), typing.get_type_hints(cls)
        summary = inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0]
        if table == f"surrogate.{next(iter(SURROGATES))}":
            lines += ["", "### `[surrogate]`", "",
                      "`kind`: the registered surrogate kind (string, default `\"forest\"`; "
                      f"registered: {', '.join(f'`{k}`' for k in SURROGATES)}); its settings "
                      "are the table `[surrogate.<kind>]`."]
        if table == "controller":
            summary += (" Beside these keys, `method` chooses the control method (string, "
                        "default `\"cost_identification\"`; registered: "
                        + ", ".join(f"`{k}`" for k in METHODS)
                        + "); a method's own settings are the table `[controller.<method>]`.")
        lines += ["", f"### `[{table}]`", "",
                  f"{markdown_cell(' '.join(summary.split()))} "
                  f"(`{cls.__module__}.{cls.__qualname__}`)", "",
                  "| key | type | default | constraint | meaning |", "|---|---|---|---|---|"]
        for field in _fields(cls):
            meaning, declared = docs.get(field.name, ""), constraint_of(field)
            constraint = declared.text + "." if declared is not None else ""
            lines.append(f"| `{field.name}` | {_type(hints[field.name])} | "
                         f"`{_default(field)}` | {markdown_cell(constraint.strip()) or '-'} | "
                         f"{markdown_cell(meaning.strip())} |")
    return "\n".join(lines) + "\n"


def _argument_row(flags, options) -> str:
    """A table row of one argument: how it is written, what it means."""
    if not flags[0].startswith("-"):
        return f"| `{flags[0]}` | {markdown_cell(options['help'])} |"
    takes_value = options.get("action") not in ("store_true", "version")
    metavar = options.get("metavar") or flags[-1].lstrip("-").upper()
    shown = ", ".join(flags) + (f" {metavar}" if takes_value else "")
    shown += " ..." if options.get("nargs") == "+" else ""
    return f"| `{shown}` | {markdown_cell(options['help'])} |"


def cli_reference() -> str:
    """Markdown: the command line from its declared arguments (:mod:`jaxmpc.cli`), a table
    per command, with its usage and examples."""
    import os

    from jaxmpc.cli import COMMAND_ARGUMENTS, DESCRIPTION, EXAMPLES, arguments_of, command_parsers

    width = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal: the page must not vary
    try:
        parser, commands = command_parsers()
        header = ["| argument | meaning |", "|---|---|"]
        blocks = [DESCRIPTION, "", "```text", parser.format_usage().strip(), "```", "",
                  *header, *(_argument_row(*a) for a in arguments_of(None))]
        for name, command in commands.items():
            blocks += ["", f"### `jaxmpc {name}`", "", COMMAND_ARGUMENTS[name][0].capitalize()
                       + ".", "", "```text", command.format_usage().strip(), "```", "",
                       *header, *(_argument_row(*a) for a in arguments_of(name)), "",
                       "```text", *(line.strip().removeprefix("example: ")
                                    for line in EXAMPLES[name].splitlines()), "```"]
    finally:
        if width is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = width
    return "\n".join(blocks) + "\n"


SECTIONS = {
    "config-reference": config_reference,
    "cli-reference": cli_reference,
}
