"""MkDocs hooks: the reference pages generated from the code at build time.

``mkdocs.yml`` loads this file (``hooks:``). At every build it

- generates ``reference/cli.md`` from the argparse parser of :mod:`rhc_toolbox.cli`,
  ``reference/scenario.md`` from the scenario dataclasses, the option classes, the
  registry and the validation checks, and ``reference/outputs.md`` from the declared
  per-vehicle quantities and :class:`rhc_toolbox.sim.result.SimulationResult`, so none of
  them can drift from the code;
- sets ``RHC_QUICK=1`` (unless set) and a non-interactive matplotlib for the notebooks,
  which mkdocs-jupyter executes (``docs/notebooks`` and ``docs/changelog.md`` are
  symbolic links to ``notebooks/`` and ``CHANGELOG.md``, not copies);
- mirrors the installed layout of the package (``solvers/`` and ``scenarios/`` inside
  ``rhc_toolbox``, the ``package-dir`` mapping of ``pyproject.toml``) as a tree of
  symbolic links in ``build/docs-src`` for mkdocstrings, which cannot follow setuptools'
  mapping of an editable install.

The page generators (:func:`cli_reference`, :func:`scenario_reference`,
:func:`outputs_reference`) import no MkDocs module, so the tests call them directly.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import inspect
import math
import os
import re
import shutil
import textwrap
import tomllib
import types
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
"""The repository's root (the folder of ``mkdocs.yml``)."""

SOURCE_MIRROR = ROOT / "build" / "docs-src"
"""Where the installed layout is mirrored for mkdocstrings (``paths`` in ``mkdocs.yml``)."""

GENERATED = ("reference/cli.md", "reference/scenario.md", "reference/outputs.md")
"""The pages this module writes at build time (they are not files in ``docs/``)."""


# --- text helpers -----------------------------------------------------------------------


_ROLE = re.compile(r":(?:class|func|data|mod|attr|meth|obj):`(~?)([^`]+)`")


def rst_to_markdown(text: str) -> str:
    """Docstring text (reST roles and double back-quotes) as Markdown."""

    def role(match: re.Match[str]) -> str:
        target = match.group(2)
        return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"

    return _ROLE.sub(role, text).replace("``", "`")


def cell(text: str) -> str:
    """``text`` made safe for one Markdown table cell (one line, pipes and angle brackets
    escaped outside code spans)."""
    parts = re.split(r"(`[^`]*`)", " ".join(text.split()))
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) > 1:
            out.append(part.replace("|", "\\|"))
        else:
            out.append(part.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;"))
    return "".join(out)


def code(text: str) -> str:
    """``text`` as an inline code span."""
    return f"`{text}`" if "`" not in text else f"`` {text} ``"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table (cells already escaped with :func:`cell`)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def docstring_sections(obj: object) -> tuple[str, dict[str, str]]:
    """The prose of a numpy-style docstring (before its first section) and the
    descriptions of its ``Attributes`` entries by name (``a, b`` entries give both)."""
    doc = inspect.getdoc(obj) or ""
    lines = doc.splitlines()
    prose: list[str] = []
    entries: dict[str, str] = {}
    i = 0
    while i < len(lines):
        if i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()):
            break
        prose.append(lines[i])
        i += 1
    while i < len(lines):
        title = lines[i].strip()
        i += 2
        body: list[str] = []
        while i < len(lines) and not (
            i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip())
        ):
            body.append(lines[i])
            i += 1
        if title != "Attributes":
            continue
        name: str | None = None
        text: list[str] = []
        for line in [*body, ""]:
            if line and not line.startswith(" "):
                if name is not None:
                    for key in name.split(","):
                        entries[key.strip()] = " ".join(" ".join(text).split())
                name, text = line.strip(), []
            elif line.strip():
                text.append(line.strip())
        if name is not None:
            for key in name.split(","):
                entries[key.strip()] = " ".join(" ".join(text).split())
    return "\n".join(prose).strip(), entries


# --- the CLI reference ------------------------------------------------------------------


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands of ``parser`` by name, in the order they were added."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _argument_rows(parser: argparse.ArgumentParser) -> list[list[str]]:
    formatter = parser._get_formatter()
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction | argparse._HelpAction):
            continue
        if action.option_strings:
            name = ", ".join(action.option_strings)
            if action.nargs != 0:
                name += " " + formatter._format_args(action, action.dest.upper())
        else:
            name = formatter._metavar_formatter(action, action.dest)(1)[0]
            if action.nargs == "?":
                name = f"[{name}]"
            elif action.nargs == "+":
                name = f"{name} [{name} ...]"
        help_text = formatter._expand_help(action) if action.help else ""
        rows.append([cell(code(name)), cell(help_text)])
    return rows


def cli_reference() -> str:
    """The CLI reference page: every subcommand of ``rhc-toolbox`` with its usage, every
    argument with its help (and default), and its example, from
    :func:`rhc_toolbox.cli.build_parser`."""
    from rhc_toolbox.cli import build_parser

    parser = build_parser()
    out = [
        "# Command line\n",
        "<!-- generated by docs/hooks.py from rhc_toolbox.cli.build_parser(); do not edit -->\n",
        "This page is generated at build time from the argument parser of "
        "`rhc_toolbox.cli`, so it is what `rhc-toolbox … --help` prints. Bad input (an "
        "invalid field, an unknown name, an output folder that cannot be written) is one "
        "line on stderr naming the field, exit code 2, nothing written; `check-gains` exits "
        "1 when a condition fails; Ctrl-C exits 130.\n",
        f"```text\n{parser.format_usage().strip()}\n```\n",
        table(["argument", "help"], _argument_rows(parser)),
    ]
    if parser.epilog:
        out.append(f"```text\n{parser.epilog}\n```\n")
    for name, sub in _subcommands(parser).items():
        out.append(f"## `rhc-toolbox {name}`\n")
        if sub.description:
            out.append(cell(sub.description) + "\n")
        out.append(f"```text\n{sub.format_usage().strip()}\n```\n")
        out.append(table(["argument", "help"], _argument_rows(sub)))
        if sub.epilog:
            out.append(f"```text\n{sub.epilog}\n```\n")
    return "\n".join(out)


# --- the scenario schema ----------------------------------------------------------------


class Rule(typing.NamedTuple):
    """One validation rule of a field, read from a ``check(...)`` call or a raised
    ``ScenarioError(...)`` of the code: the field's name and the message's text up to
    its ``(got …)``."""

    field: str
    text: str


class _Rules:
    """Collects the rules of a function's body from its AST (see :func:`rules_of`)."""

    def __init__(self, module: types.ModuleType) -> None:
        self.module = module
        self.found: list[Rule] = []

    def render(self, node: ast.expr, env: Mapping[str, ast.expr]) -> str:
        """The text of a message or field expression: literals as written, names bound
        to literals or module constants by their values, anything else as its source."""
        if isinstance(node, ast.Constant):
            return str(node.value)
        if isinstance(node, ast.JoinedStr):
            return "".join(self.render(part, env) for part in node.values)
        if isinstance(node, ast.FormattedValue):
            value = node.value
            if isinstance(value, ast.Name) and value.id in env:
                return self.render(env[value.id], env)
            spec = self.render(node.format_spec, env) if node.format_spec else ""
            try:
                result = eval(  # the module's own constant expressions
                    compile(ast.Expression(value), "<docs>", "eval"), vars(self.module)
                )
                return format(result, spec)
            except Exception:
                source = ast.unparse(value)
                source = re.sub(r"^(self|options|s|c|gyre)\.", "", source)
                return "{" + (source if len(source) <= 24 else "…") + "}"
        if isinstance(node, ast.IfExp):
            return f"{self.render(node.body, env)} / {self.render(node.orelse, env)}"
        if isinstance(node, ast.Name) and node.id in env:
            return self.render(env[node.id], env)
        return "{" + ast.unparse(node) + "}"

    def field(self, node: ast.expr, env: Mapping[str, ast.expr]) -> str | None:
        if isinstance(node, ast.Name):
            node = env.get(node.id, node)
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            return node.value
        if isinstance(node, ast.JoinedStr):
            text = re.sub(r"\[\{[^}]*\}\]", "", self.render(node, env))
            return None if "{" in text else text
        return None

    def add(self, field: str, text: str) -> None:
        """A rule of ``field``; one about an indexed entry (``schedule[0].start``) is
        filed under the key (``schedule.start``) and names the entry."""
        key = re.sub(r"\[\d+\]", "", field)
        self.found.append(Rule(key, text if key == field else f"{field}: {text}"))

    def visit(self, body: Sequence[ast.stmt], env: Mapping[str, ast.expr]) -> None:
        for stmt in body:
            literal_loop = (
                isinstance(stmt, ast.For)
                and isinstance(stmt.target, ast.Name)
                and isinstance(stmt.iter, ast.Tuple | ast.List)
            )
            if literal_loop:
                assert isinstance(stmt, ast.For) and isinstance(stmt.target, ast.Name)
                assert isinstance(stmt.iter, ast.Tuple | ast.List)
                for item in stmt.iter.elts:
                    self.visit(stmt.body, {**env, stmt.target.id: item})
                continue
            for node in ast.walk(stmt):
                if isinstance(node, ast.Call):
                    self.call(node, env)

    def call(self, node: ast.Call, env: Mapping[str, ast.expr]) -> None:
        name = node.func.id if isinstance(node.func, ast.Name) else None
        if name in ("check", "ScenarioError") and len(node.args) >= 2:
            field = self.field(node.args[0 if name == "ScenarioError" else 1], env)
            message = node.args[1 if name == "ScenarioError" else 2] if field else None
            if field and message is not None:
                text = self.render(message, env).split(" (got")[0].strip()
                self.add(field, text)
            return
        helper = getattr(self.module, name, None) if name else None
        if inspect.isfunction(helper) and helper.__module__ == self.module.__name__:
            tree = ast.parse(textwrap.dedent(inspect.getsource(helper))).body[0]
            assert isinstance(tree, ast.FunctionDef)
            params = [a.arg for a in tree.args.args]
            defaults = dict(zip(params[::-1], tree.args.defaults[::-1], strict=False))
            given = [*zip(params, node.args, strict=False)]
            given += [(k.arg, k.value) for k in node.keywords if k.arg]
            bound: dict[str, ast.expr] = dict(defaults)
            for param, arg in given:
                value = env.get(arg.id) if isinstance(arg, ast.Name) else arg
                if value is not None and not isinstance(value, ast.Name):
                    bound[param] = value  # a literal or an expression of the caller's
            self.visit(tree.body, bound)


def rules_of(function: Callable[..., Any]) -> list[Rule]:
    """The validation rules in ``function``'s body and in the helpers of its module that
    it calls (``check_budget``, ``check_nlp``, …), with loops over literal field names
    unrolled and module constants (``MAX_PARTICLES``) given by their values."""
    module = inspect.getmodule(function)
    assert module is not None
    tree = ast.parse(textwrap.dedent(inspect.getsource(function))).body[0]
    assert isinstance(tree, ast.FunctionDef)
    collector = _Rules(module)
    collector.visit(tree.body, {})
    return collector.found


def class_rules(cls: type[Any]) -> dict[str, list[str]]:
    """The rules of a dataclass's ``__post_init__`` and its bases', by field."""
    rules: dict[str, list[str]] = {}
    for klass in reversed(cls.__mro__):
        if "__post_init__" in vars(klass):
            for rule in rules_of(vars(klass)["__post_init__"]):
                texts = rules.setdefault(rule.field, [])
                if rule.text not in texts:
                    texts.append(rule.text)
    return rules


def type_name(annotation: Any) -> str:
    """A field's annotation in the words of a TOML file."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (types.UnionType, typing.Union) and type(None) in args:
        (inner,) = (a for a in args if a is not type(None))
        return f"{type_name(inner)} (optional)"
    simple = {float: "float", int: "integer", bool: "boolean", str: "string"}
    if annotation in simple:
        return simple[annotation]
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {type_name(args[0])}"
        return "[" + ", ".join(type_name(a) for a in args) + "]"
    if origin in (dict, Mapping):
        return f"table of {type_name(args[1])}"
    if dataclasses.is_dataclass(annotation):
        return "table"
    return str(annotation)  # pragma: no cover


def toml_value(value: Any) -> str:
    """A default value as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        items = ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items())
        return "{" + items + "}"
    return repr(value)


def default_of(field: dataclasses.Field[Any]) -> str:
    """A field's default for the schema: its TOML value, ``required`` or, for an optional
    sub-table, ``absent``."""
    if field.default is not dataclasses.MISSING:
        return "absent" if field.default is None else code(toml_value(field.default))
    if field.default_factory is not dataclasses.MISSING:
        return code(toml_value(field.default_factory()))
    return "required"


def _nested(annotation: Any) -> tuple[type[Any], str] | None:
    """The dataclass a field holds (a sub-table, an optional one or an array of tables)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (types.UnionType, typing.Union):
        inner = [a for a in args if a is not type(None)]
        return _nested(inner[0]) if len(inner) == 1 else None
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        found = _nested(args[0])
        return (found[0], "array") if found else None
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return annotation, "table"
    return None


def field_rows(
    cls: type[Any],
    extra_rules: Mapping[str, list[str]] | None = None,
    prefix: str = "",
    inherited: Mapping[str, list[str]] | None = None,
) -> tuple[list[list[str]], list[tuple[str, type[Any], str]]]:
    """The rows (key, type, default, allowed, description) of a dataclass's fields and
    the sub-tables it holds (path, class, kind).

    ``extra_rules`` are the checks across tables by dotted path (``prefix`` + key),
    ``inherited`` the checks of the enclosing table's class about this table's keys."""
    hints = typing.get_type_hints(cls)
    rules = {**(inherited or {})}
    for key, texts in class_rules(cls).items():
        rules[key] = [*rules.get(key, []), *texts]
    _, described = docstring_sections(cls)
    rows, nested = [], []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        allowed = [*rules.get(f.name, []), *(extra_rules or {}).get(f"{prefix}{f.name}", [])]
        sub = _nested(hint)
        if sub:
            nested.append((f"{prefix}{f.name}", sub[0], sub[1]))
        rows.append(
            [
                cell(code(f.name)),
                cell(type_name(hint)),
                cell(default_of(f)),
                cell("; ".join(rst_to_markdown(a) for a in allowed) if allowed else "—"),
                cell(rst_to_markdown(described.get(f.name, ""))),
            ]
        )
    return rows, nested


FIELD_HEADER = ("key", "type", "default", "allowed (from the checks)", "description")


def _fields_table(rows: list[list[str]]) -> str:
    """The fields table, without the description column when no field has one."""
    if any(row[-1] for row in rows):
        return table(FIELD_HEADER, rows)
    return table(FIELD_HEADER[:-1], [row[:-1] for row in rows])


def _table_section(
    path: str,
    cls: type[Any],
    kind: str,
    across: Mapping[str, list[str]],
    level: int,
    inherited: Mapping[str, list[str]] | None = None,
) -> list[str]:
    title = f"[[{path}]]" if kind == "array" else f"[{path}]"
    prose, _ = docstring_sections(cls)
    rows, nested = field_rows(cls, across, prefix=f"{path}.", inherited=inherited)
    out = [f"{'#' * level} `{title}`\n", f"*{code(cls.__qualname__)}*\n"]
    if prose:
        out.append(rst_to_markdown(prose) + "\n")
    out.append(_fields_table(rows))
    own = class_rules(cls)
    for sub_path, sub_cls, sub_kind in nested:
        name = sub_path.rsplit(".", 1)[-1]
        sub_rules = {k.split(".", 1)[1]: v for k, v in own.items() if k.startswith(f"{name}.")}
        out += _table_section(sub_path, sub_cls, sub_kind, across, level + 1, sub_rules)
    return out


def _across_tables() -> dict[str, list[str]]:
    """The checks that span tables (:mod:`rhc_toolbox.config.parse`,
    :mod:`rhc_toolbox.world.checks`), by dotted field."""
    from rhc_toolbox.config import parse
    from rhc_toolbox.world import checks

    found: dict[str, list[str]] = {}
    functions = (
        parse.parse_scenario,
        parse._check_consistency,
        parse._check_sizes,
        checks.check_world,
        checks.check_current,
    )
    for function in functions:
        for rule in rules_of(function):
            texts = found.setdefault(rule.field, [])
            if rule.text not in texts:
                texts.append(rule.text)
    return found


def _named_sections(
    title: str, path: str, specs: Sequence[Any], across: Mapping[str, list[str]]
) -> list[str]:
    from rhc_toolbox.config import registry

    names = ", ".join(code(f'"{n}"') for n in registry.names(tuple(specs)))
    out = [
        f"## `[{path}]`\n",
        f"{title} The table's `name` (required) is one of {names}; every other key belongs "
        "to at least one entry's options below and is checked by each entry that declares "
        "it, so a file may keep the keys of several entries (`--set "
        f"{path}.name=...` switches between them). An unknown key is an error.\n",
    ]
    by_class: dict[type[Any], list[str]] = {}
    for spec in specs:
        by_class.setdefault(spec.options, []).append(spec.name)
    for cls, entry_names in by_class.items():
        spec = next(s for s in specs if s.options is cls)
        label = ", ".join(f'name = "{n}"' for n in entry_names)
        prose, _ = docstring_sections(cls)
        out.append(f"### `{label}`\n")
        out.append(f"*{code(cls.__qualname__)}* — {cell(spec.description)}\n")
        if prose:
            out.append(rst_to_markdown(prose) + "\n")
        rows, _ = field_rows(cls, across, prefix=f"{path}.")
        out.append(_fields_table(rows) if rows else "No options.\n")
    return out


def scenario_reference() -> str:
    """The scenario file schema: every table and key with its type, default, the allowed
    values the validation checks (read from their source) and the description."""
    from rhc_toolbox.config import layout, parse, registry, scenario

    across = _across_tables()
    hints = typing.get_type_hints(scenario.Scenario)
    top_rows = []
    for key in scenario.TOP_LEVEL:
        kind = hints[key]
        if key in scenario.CORE_TABLES or key in ("solver", "estimator"):
            top_rows.append([cell(code(key)), "table", "required", f"see [`[{key}]`](#{key})", ""])
            continue
        allowed = across.get(key, [])
        if key == "seed":
            allowed = [*allowed, "must be an integer ≥ 0"]
        top_rows.append(
            [cell(code(key)), type_name(kind), "required", cell("; ".join(allowed) or "—"), ""]
        )
    for key in scenario.OPTIONAL_TABLES:
        top_rows.append([cell(code(key)), "table", "optional", f"see [`[{key}]`](#{key})", ""])
    out = [
        "# Scenario files\n",
        "<!-- generated by docs/hooks.py from rhc_toolbox.config; do not edit -->\n",
        "This page is generated at build time from the frozen dataclasses of "
        "`rhc_toolbox.config.scenario` and `rhc_toolbox.config.options`, the registry "
        "(`rhc_toolbox.config.registry`) and the validation code: the *allowed* column is "
        "the text of each `check(...)` (and `ScenarioError(...)`) that the loader runs for "
        "the key, read from the source, with the named limits (e.g. `MAX_PARTICLES`) given "
        "by their values; a `{name}` in it is a value known only at load time (another "
        "field, a derived bound). A key without a check beyond its type shows —. Every "
        "value is also type-checked (numbers must be finite, a boolean is not a number, "
        "arrays have the stated length) and an unknown key is an error, named by its "
        "dotted path. `--set KEY=VALUE` and `load_scenario(name, **{KEY: value})` reach "
        "every key below by its dotted path.\n",
        "## Top level\n",
        table(["key", "type", "default", "allowed (from the checks)", "description"], top_rows),
    ]
    for key, cls in scenario.CORE_TABLES.items():
        out += _table_section(key, cls, "table", across, 2)
    for key, cls in scenario.OPTIONAL_TABLES.items():  # may be left out: the paper's
        out += _table_section(key, cls, "optional table (left out: its defaults)", across, 2)
    out += _named_sections("The RHC backend and its options.", "solver", registry.BACKENDS, across)
    out += _named_sections(
        "The ocean-current estimator and its options.", "estimator", registry.ESTIMATORS, across
    )
    tables = (*scenario.CORE_TABLES, *scenario.OPTIONAL_TABLES, "duration")
    leftover = sorted(k for k in across if k.split(".")[0] in tables)
    out.append("## Checks across tables\n")
    out.append(
        "Run after every table has passed its own checks "
        "(`rhc_toolbox.config.parse`, `rhc_toolbox.world.checks`); they also appear in "
        "the rows of their keys above.\n"
    )
    out.append(
        table(
            ["key", "allowed (from the checks)"],
            [[cell(code(k)), cell("; ".join(across[k]))] for k in leftover],
        )
    )
    out.append("## Generated layouts\n")
    out.append(
        "Not dataclass fields: requests that `rhc_toolbox.config.layout.expand` turns into "
        "the explicit lists above before validation. Their description is the module's "
        f"docstring (shapes: {', '.join(layout.SHAPES)}; graphs: "
        f"{', '.join(layout.GRAPHS)}):\n"
    )
    prose = inspect.getdoc(layout) or ""
    out.append(rst_to_markdown(prose.split("\n\n", 1)[1] if "\n\n" in prose else prose) + "\n")
    out.append("## Limits\n")
    limits = [
        (name, getattr(module, name))
        for module in (scenario, parse, importlib.import_module("rhc_toolbox.config.options"))
        for name in sorted(vars(module))
        if name.startswith(("MAX_", "PROBLEM_SIZE"))
        and isinstance(getattr(module, name), int | float)
    ]
    out.append(
        table(
            ["limit", "value"],
            [[cell(code(name)), cell(code(f"{value:g}"))] for name, value in limits],
        )
    )
    out.append(
        "\nEach limit's docstring (the measurement behind it) is in the "
        "[API reference](api/config.md).\n"
    )
    return "\n".join(out)


# --- the outputs reference --------------------------------------------------------------


def _summary_keys() -> Iterator[tuple[str, str, bool]]:
    """(key, source of its value, conditional) for every entry of
    ``SimulationResult.summary``, read from its ``return {...}``."""
    from rhc_toolbox.sim import result
    from rhc_toolbox.sim.quantities import quantities

    tree = ast.parse(textwrap.dedent(inspect.getsource(result.SimulationResult.summary)))
    returned = next(n.value for n in ast.walk(tree) if isinstance(n, ast.Return))
    assert isinstance(returned, ast.Dict)
    for key, value in zip(returned.keys, returned.values, strict=True):
        if isinstance(key, ast.Constant):
            yield str(key.value), ast.unparse(value), False
        elif isinstance(value, ast.DictComp):  # the quantities' entries
            for q in quantities():
                if q.summary_key is not None and q.summarize is not None:
                    yield q.summary_key, f"{q.summarize.__name__}({q.name})", False
        elif isinstance(value, ast.IfExp) and isinstance(value.body, ast.Dict):
            for k, v in zip(value.body.keys, value.body.values, strict=True):
                if isinstance(k, ast.Constant):
                    yield str(k.value), ast.unparse(v), True


def outputs_reference() -> str:
    """The ``summary.json`` and ``result.npz`` reference: every summary entry (read from
    ``SimulationResult.summary``) and every saved array (the declared quantities of
    :class:`~rhc_toolbox.sim.quantities.VehicleQuantities` and the run's arrays)."""
    from rhc_toolbox.sim import result
    from rhc_toolbox.sim.quantities import VehicleQuantities, quantities

    _, q_docs = docstring_sections(VehicleQuantities)
    _, r_docs = docstring_sections(result.SimulationResult)
    out = [
        "# Run outputs\n",
        "<!-- generated by docs/hooks.py from rhc_toolbox.sim; do not edit -->\n",
        "`rhc-toolbox run --out DIR` and `SimulationResult.save(DIR)` write "
        "`DIR/summary.json` and `DIR/result.npz`; `SimulationResult.load(DIR)` reads them "
        "back. This page is generated at build time from `SimulationResult.summary`, "
        "`SimulationResult.save` and the per-vehicle quantities declared once in "
        "`rhc_toolbox.sim.quantities.VehicleQuantities`.\n",
        "## `summary.json`\n",
        "*contract*: promised by the command-line contract (DESIGN.md §6, "
        "`CONTRACT_KEYS`); *printed*: printed by `rhc-toolbox run` (`HEADLINE_KEYS`). "
        "The last column is the code that computes the entry.\n",
    ]
    rows = []
    for key, source, conditional in _summary_keys():
        marks = [
            *(["contract"] if key in result.CONTRACT_KEYS else []),
            *(["printed"] if key in result.HEADLINE_KEYS else []),
            *(["with diagnostics only"] if conditional else []),
        ]
        rows.append([cell(code(key)), ", ".join(marks), cell(code(source))])
    out.append(table(["key", "notes", "computed as"], rows))
    out.append("\n## `result.npz`\n")
    out.append(
        "K is the number of control steps (duration / δt), N the number of vehicles, P = "
        "N(N − 1)/2 the number of vehicle pairs. A *sample* is a state after each step, the "
        "initial one first (K + 1 rows). *Diagnostic* arrays are saved only by runs with "
        "diagnostics (`run --diagnostics`, `simulate(..., diagnostics=True)`); *fill* is the "
        "value a loaded result gets for an array that an older file lacks.\n"
    )
    run_rows = [
        ["`time`", "(K+1,)", "float64", "", cell(rst_to_markdown(r_docs.get("time", "")))],
        ["`errors`", "(K+1,)", "float64", "", cell(rst_to_markdown(r_docs.get("errors", "")))],
        ["`distances`", "(K+1, P)", "float64", "", cell(rst_to_markdown(r_docs["distances"]))],
    ]
    for q in quantities():
        steps = "K+1" if q.sample else "K"
        shape = "(" + ", ".join([steps, "N", *(str(s) for s in q.shape)]) + ")"
        marks = [
            *(["sample"] if q.sample else []),
            *(["diagnostic"] if q.diagnostic else []),
            *([f"fill {q.fill!r}"] if q.fill is not None else []),
        ]
        run_rows.append(
            [
                cell(code(q.name)),
                shape,
                q.dtype,
                cell(", ".join(marks)),
                cell(rst_to_markdown(q_docs.get(q.name, ""))),
            ]
        )
    for name in ("convergence_steps", "convergence_history"):
        run_rows.append(
            [cell(code(name)), "", "", "diagnostic", cell(rst_to_markdown(r_docs[name]))]
        )
    run_rows.append(
        [
            cell(code("component__<name>")),
            "(K, N)",
            "float64",
            "",
            cell(rst_to_markdown(r_docs["components"])),
        ]
    )
    meta = ast.parse(textwrap.dedent(inspect.getsource(result.SimulationResult.save)))
    meta_keys = [
        str(k.value)
        for node in ast.walk(meta)
        if isinstance(node, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id == "meta" for t in node.targets)
        and isinstance(node.value, ast.Dict)
        for k in node.value.keys
        if isinstance(k, ast.Constant)
    ]
    run_rows.append(
        [
            cell(code("meta")),
            "()",
            "str",
            "",
            cell(
                "JSON text with the keys "
                + ", ".join(code(k) for k in meta_keys)
                + " (and `diagnostics` when recorded): the resolved scenario, from which "
                "`load` rebuilds the `Scenario`"
            ),
        ]
    )
    out.append(table(["array", "shape", "dtype", "notes", "description"], run_rows))
    return "\n".join(out)


# --- MkDocs events ----------------------------------------------------------------------


def mirror_sources(target: Path = SOURCE_MIRROR) -> Path:
    """Mirror the installed layout of the package in ``target`` (symbolic links): the
    package ``rhc_toolbox`` with the folders that ``[tool.setuptools.package-dir]`` maps
    into it (``solvers/`` as ``rhc_toolbox/solvers``, ``scenarios/`` as
    ``rhc_toolbox/scenarios``)."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    mapping: dict[str, str] = pyproject["tool"]["setuptools"]["package-dir"]
    if target.exists():
        shutil.rmtree(target)
    package = target / "rhc_toolbox"
    package.mkdir(parents=True)
    source = ROOT / mapping.get("rhc_toolbox", "rhc_toolbox")
    mapped = {name.split(".", 1)[1]: folder for name, folder in mapping.items() if "." in name}
    for entry in source.iterdir():
        if entry.name == "__init__.py":  # a copy: griffe resolves the package's folder from it
            shutil.copy2(entry, package / entry.name)
        elif entry.name != "__pycache__" and entry.name not in mapped:
            (package / entry.name).symlink_to(entry)
    for name, folder in mapped.items():
        (package / name.replace(".", "/")).symlink_to(ROOT / folder)
    return target


def on_startup(command: str, dirty: bool) -> None:
    """The source mirror, before any plugin reads its configuration: mkdocstrings
    resolves its ``paths`` in its own ``on_config``, which runs before this file's."""
    mirror_sources()


def on_config(config: Any) -> Any:
    """Quick mode for the notebooks and a non-interactive matplotlib."""
    os.environ.setdefault("RHC_QUICK", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    return config


def on_files(files: Any, config: Any) -> Any:
    """Add the generated reference pages."""
    from mkdocs.structure.files import File

    for uri, make in zip(
        GENERATED, (cli_reference, scenario_reference, outputs_reference), strict=True
    ):
        files.append(File.generated(config, uri, content=make()))
    return files
