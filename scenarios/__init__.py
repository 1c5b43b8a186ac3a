"""Bundled scenario files and the loader (``rhc_toolbox.scenarios``).

Scenario files are TOML (DESIGN.md §6). Bundled ones ship as package data and are
addressed by name (``paper-square`` ↔ ``paper_square.toml``); anything else is a path.
Overrides use dotted paths, ``solver.generations=100``, and reach every field.

A relative ``current.grid.file`` (or ``forecast.grid.file``) is resolved against the
scenario file's folder (the package's scenario folder for a bundled one) when the file
is loaded, so the resolved scenario holds an absolute path; a path given as an override
is taken as it is (relative to the working directory).
"""

from __future__ import annotations

import copy
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, TypeAlias

from rhc_toolbox.config.parse import parse_scenario
from rhc_toolbox.config.scenario import OPTIONAL_TABLES, Scenario
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.world.checks import check_world

ScenarioLike: TypeAlias = Scenario | str | os.PathLike[str]
"""A validated :class:`Scenario`, a bundled scenario's name or a scenario file's path."""

__all__ = [
    "ScenarioLike",
    "apply_overrides",
    "as_scenario",
    "bundled",
    "load_scenario",
    "parse_assignment",
    "read_scenario",
    "resolve_paths",
    "scenario_from_dict",
]


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate plain nested data (parsed TOML) into a :class:`Scenario`: the structure
    and the checks across tables (:func:`rhc_toolbox.config.parse.parse_scenario`), then
    the world's checks (:func:`rhc_toolbox.world.checks.check_world`).

    Raises
    ------
    ScenarioError
        Naming the first offending field and what is allowed.
    """
    return check_world(parse_scenario(data))


def bundled() -> tuple[str, ...]:
    """Names of the bundled scenarios (file stem with ``_`` shown as ``-``)."""
    root = resources.files(__name__)
    stems = (p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))
    return tuple(sorted(stem.replace("_", "-") for stem in stems))


def read_scenario(name_or_path: str | Path) -> dict[str, Any]:
    """Read a bundled scenario by name, or a TOML file by path, into plain data.

    A relative ``current.grid.file`` is made absolute against the scenario's folder.

    Raises
    ------
    ScenarioError
        If the name is neither bundled nor an existing file, or the file cannot be read,
        is not UTF-8 text or not valid TOML.
    """
    text = str(name_or_path)
    data, folder = read_named_toml(text, __name__, text.replace("-", "_"), "scenario", bundled())
    return resolve_paths(data, folder)


def read_named_toml(
    text: str, package: str, stem: str, kind: str, names: Sequence[str]
) -> tuple[dict[str, Any], Path]:
    """The bundled file ``stem``.toml of ``package`` when ``text`` names one (and does not
    end in ``.toml``), else the file at path ``text``: its plain data and its folder.

    Raises
    ------
    ScenarioError
        Under ``kind``: neither bundled (``names`` listed) nor an existing file, a file
        that cannot be read, is not UTF-8 text or not valid TOML.
    """
    root = resources.files(package)
    candidate = root / f"{stem}.toml"
    path = Path(text)
    if not text.endswith(".toml") and candidate.is_file():
        raw, folder = _read_text(candidate, text, kind), Path(str(root))
    elif path.is_file():
        raw, folder = _read_text(path, text, kind), path.resolve().parent
    else:
        raise ScenarioError(
            kind, f"no bundled {kind} or file named {text!r}; bundled: {', '.join(names)}"
        )
    try:
        return tomllib.loads(raw), folder
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(kind, f"{text} is not valid TOML: {error}") from None


def _read_text(file: Traversable | Path, text: str, kind: str) -> str:
    """The UTF-8 text of ``file`` (named ``text`` to the user); a file that cannot be read
    or is not UTF-8 text is a :class:`ScenarioError` under ``kind``."""
    try:
        data = file.read_bytes()
    except OSError as error:
        raise ScenarioError(kind, f"cannot read {text} ({error.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(
            kind,
            f"{text} is not UTF-8 text (byte 0x{data[error.start]:02x} at offset "
            f"{error.start}); a {kind} file must be UTF-8 TOML",
        ) from None


def resolve_paths(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``data`` with a relative ``current.grid.file`` (and ``forecast.grid.file``) made
    absolute against ``folder``."""
    for table in ("current", "forecast"):
        section = data.get(table)
        grid = section.get("grid") if isinstance(section, dict) else None
        file = grid.get("file") if isinstance(grid, dict) else None
        if (
            isinstance(grid, dict)
            and isinstance(file, str)
            and file
            and not Path(file).is_absolute()
        ):
            grid["file"] = str(folder / file)
    return data


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key.path=value``; the value is read as TOML, else kept as a string."""
    if "=" not in text:
        raise ScenarioError("--set", f"expected key=value (got {text!r})")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ScenarioError("--set", f"empty key in {text!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return a copy of ``data`` with dotted-path ``overrides`` applied.

    ``a.b=value`` and ``a__b=value`` are equivalent. A path through a non-table is an
    error (an optional table the file leaves out, such as ``communication``, is created);
    a new leaf key is left for validation to accept or reject.
    """
    result = copy.deepcopy(dict(data))
    for dotted, value in overrides.items():
        parts = dotted.replace("__", ".").split(".")
        node: Any = result
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None and depth == 0 and part in OPTIONAL_TABLES:
                child = node[part] = {}  # an optional table the file leaves out
            if not isinstance(child, dict):
                where = ".".join(parts[: depth + 1])
                raise ScenarioError(dotted, f"{where} is not a table that can be overridden")
            node = child
        node[parts[-1]] = value
    return result


def load_scenario(name_or_path: str | Path = "paper-square", **overrides: Any) -> Scenario:
    """Load, override and validate a scenario.

    Parameters
    ----------
    name_or_path
        A bundled name (``"paper-square"``) or a path to a TOML file.
    **overrides
        Dotted-path overrides, e.g. ``load_scenario("paper-square",
        **{"solver.generations": 100})`` or ``controller__horizon=15``.

    Raises
    ------
    ScenarioError
        On any invalid field, naming it and the allowed range.
    """
    return scenario_from_dict(apply_overrides(read_scenario(name_or_path), overrides))


def as_scenario(scenario: ScenarioLike) -> Scenario:
    """``scenario`` itself when it is a :class:`Scenario`, else the scenario loaded from a
    bundled name or a file path (:func:`load_scenario`, no overrides).

    The public functions that take a scenario (``simulate``, ``ClosedLoop``,
    ``check_gains``, ``compare_solvers``) accept all three through this.

    Raises
    ------
    ScenarioError
        Under ``scenario``: neither a Scenario, nor a string or path; or what
        :func:`load_scenario` raises.
    """
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | os.PathLike):
        return load_scenario(os.fspath(scenario))
    raise ScenarioError(
        "scenario",
        "must be a Scenario, a bundled scenario name or the path of a TOML file "
        f"(got {type(scenario).__name__})",
    )
