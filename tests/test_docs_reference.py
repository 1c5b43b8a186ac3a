"""The generated reference pages (``docs/hooks.py``) cover the code, the API pages cover
every public module, and the CLI's help answers questions (defaults, TOML, examples)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import importlib.util
import pkgutil
import re
import shlex
import sys
import types
import typing
from pathlib import Path
from typing import Any

import pytest

import rhc_toolbox
from rhc_toolbox.cli import build_parser
from rhc_toolbox.config import registry, scenario
from rhc_toolbox.sim import result
from rhc_toolbox.sim.quantities import quantities

ROOT = Path(__file__).resolve().parents[1]


def load_hooks() -> types.ModuleType:
    """docs/hooks.py as a module (it imports no MkDocs module at import time)."""
    name = "rhc_docs_hooks"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / "hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def hooks() -> types.ModuleType:
    return load_hooks()


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


def test_version_comes_from_the_metadata() -> None:
    assert rhc_toolbox.__version__ == importlib.metadata.version("rhc-toolbox")


# --- the CLI's help ---------------------------------------------------------------------


def test_every_subcommand_and_option_is_on_the_cli_page(hooks: types.ModuleType) -> None:
    page = hooks.cli_reference()
    for name, sub in subparsers(build_parser()).items():
        assert f"## `rhc-toolbox {name}`" in page
        for action in sub._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}" in page, (name, flag)
            if not action.option_strings:  # a positional, by the name its usage shows
                shown = action.metavar if isinstance(action.metavar, str) else action.dest
                assert shown in page, (name, shown)
        assert sub.format_usage().strip() in page


@pytest.mark.parametrize("name", list(subparsers(build_parser())))
def test_every_option_shows_its_default(name: str) -> None:
    sub = subparsers(build_parser())[name]
    formatter = sub._get_formatter()
    for action in sub._actions:
        if isinstance(action, argparse._HelpAction) or action.nargs == "+":
            continue
        if not action.option_strings and action.nargs != "?":
            continue  # a required positional has no default
        text = formatter._get_help_string(action) % {"default": action.default}
        assert "default" in text, (name, action.option_strings or action.dest, text)


def test_set_says_its_values_are_toml() -> None:
    for name, sub in subparsers(build_parser()).items():
        for action in sub._actions:
            if "--set" in action.option_strings:
                assert action.help is not None and "TOML" in action.help, name


@pytest.mark.parametrize("name", list(subparsers(build_parser())))
def test_every_subcommand_has_an_example_that_parses(name: str) -> None:
    sub = subparsers(build_parser())[name]
    assert sub.epilog and sub.epilog.startswith("example:")
    lines = [line.strip() for line in sub.epilog.splitlines()[1:] if line.strip()]
    assert lines
    for line in lines:
        words = shlex.split(line)
        assert words[:2] == ["rhc-toolbox", name]
        build_parser().parse_args(words[1:])  # exits (SystemExit) on a bad example


# --- the scenario schema ----------------------------------------------------------------


def _tables() -> list[type[Any]]:
    """Every dataclass of the scenario file: the core tables and what they nest."""
    found: list[type[Any]] = []
    todo = [*scenario.CORE_TABLES.values(), *scenario.OPTIONAL_TABLES.values()]
    while todo:
        cls = todo.pop()
        if cls in found:
            continue
        found.append(cls)
        for f in dataclasses.fields(cls):
            nested = load_hooks()._nested(typing.get_type_hints(cls)[f.name])
            if nested:
                todo.append(nested[0])
    return found


def _row(page: str, key: str) -> list[str]:
    return [line for line in page.splitlines() if line.startswith(f"| `{key}` |")]


@pytest.mark.parametrize(
    "cls",
    [*_tables(), *{spec.options for spec in (*registry.BACKENDS, *registry.ESTIMATORS)}],
    ids=lambda c: c.__name__,
)
def test_every_field_is_in_the_schema_with_its_default(
    hooks: types.ModuleType, cls: type[Any]
) -> None:
    page = hooks.scenario_reference()
    assert f"*`{cls.__qualname__}`*" in page
    for f in dataclasses.fields(cls):
        rows = _row(page, f.name)
        assert rows, f.name
        assert any(hooks.default_of(f) in row for row in rows), (f.name, hooks.default_of(f))


def test_the_schema_names_the_limits_and_every_backend(hooks: types.ModuleType) -> None:
    page = hooks.scenario_reference()
    from rhc_toolbox.config import options

    assert f"must be an integer in 2..{options.MAX_PARTICLES}" in page
    assert f"must be an integer in 1..{scenario.MAX_HORIZON}" in page
    for spec in (*registry.BACKENDS, *registry.ESTIMATORS):
        assert f'name = "{spec.name}"' in page
    for key in scenario.TOP_LEVEL:
        assert _row(page, key), key


def test_rules_are_read_from_the_checks(hooks: types.ModuleType) -> None:
    rules = hooks.class_rules(scenario.ControllerConfig)
    assert rules["horizon"] == [f"must be an integer in 1..{scenario.MAX_HORIZON}"]
    assert rules["d_safe"] == ["must be > 0 m"]
    band = hooks.class_rules(scenario.CurrentConfig)  # loops over names, inherited checks
    assert band["lambda_speed"] == ["must be in [0, 1)"]
    assert "kind" in band


# --- the outputs page -------------------------------------------------------------------


def test_every_output_is_on_the_outputs_page(hooks: types.ModuleType) -> None:
    page = hooks.outputs_reference()
    for q in quantities():
        assert _row(page, q.name), q.name
        if q.summary_key:
            assert _row(page, q.summary_key), q.summary_key
    for key in (*result.CONTRACT_KEYS, *result.HEADLINE_KEYS, "time", "errors", "distances"):
        assert _row(page, key), key


# --- the API pages ----------------------------------------------------------------------


def public_modules() -> set[str]:
    """Every public module of the installed package (solvers and scenarios included)."""
    found = {"rhc_toolbox"}
    for package in ("rhc_toolbox", "rhc_toolbox.solvers", "rhc_toolbox.scenarios"):
        module = importlib.import_module(package)
        found.add(package)
        for info in pkgutil.walk_packages(module.__path__, f"{package}."):
            if not any(part.startswith("_") for part in info.name.split(".")):
                found.add(info.name)
    return found


def test_every_public_module_has_an_api_page() -> None:
    documented = set()
    for page in (ROOT / "docs" / "reference" / "api").glob("*.md"):
        documented |= set(re.findall(r"^::: (\S+)", page.read_text(encoding="utf-8"), re.M))
    assert public_modules() - documented == set()
    assert documented - public_modules() == set()


def test_every_page_is_in_the_nav() -> None:
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = text[text.index("\nnav:") :]
    hooks = load_hooks()
    for page in (ROOT / "docs").rglob("*.md"):
        rel = page.relative_to(ROOT / "docs").as_posix()
        if "notebooks" in page.parts:
            continue
        assert rel in nav, rel
    for rel in hooks.GENERATED:
        assert rel in nav, rel
    for notebook in (ROOT / "notebooks").glob("*.ipynb"):
        assert f"notebooks/{notebook.name}" in nav, notebook.name
