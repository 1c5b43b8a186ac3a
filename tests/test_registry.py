"""One registry: every backend option given with --set reaches the built backend.

For every registered backend, every option key gets a valid non-default value (derived
from its type and default, accepted by the options class) and the whole set is given
through each path a user has: ``run --solver X``, ``simulate(solver=X)`` on a scenario
that names another backend, and ``compare-solvers``. The options in force of the built
backend (recorded from the backend object itself) must carry every value.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from rhc_toolbox import compare_solvers, load_scenario, simulate, solvers
from rhc_toolbox.cli import main
from rhc_toolbox.config import registry
from rhc_toolbox.config.options import HESSIANS, LINEAR_SOLVERS, QP_SOLVERS, SWARM_OBJECTIVES
from rhc_toolbox.errors import ScenarioError

NO_ALTERNATIVE = {"linear_solver"}
"""Keys with no other value that works here: CasADi's wheels ship only MUMPS."""

CHOICES = {
    "terminal_region": ("off", "soft", "hard"),
    "objective": SWARM_OBJECTIVES,
    "qpsol": QP_SOLVERS,
    "hessian": HESSIANS,
}
"""The allowed values of each string option."""


def non_default(spec: registry.Spec) -> dict[str, Any]:
    """A valid non-default value for every option key of ``spec`` (valid together)."""
    values: dict[str, Any] = {}
    defaults = spec.options()
    for f in dataclasses.fields(spec.options):
        default = getattr(defaults, f.name)
        if f.name in NO_ALTERNATIVE:
            continue
        if isinstance(default, bool):
            value: Any = not default
        elif isinstance(default, int):
            value = default + 1
        elif isinstance(default, float):
            value = 0.9 * default if default else 0.5
        else:
            value = next(c for c in CHOICES[f.name] if c != default)
        values[f.name] = value
    spec.options(**values)  # valid together
    return values


def overrides(values: dict[str, Any]) -> dict[str, Any]:
    return {f"solver.{k}": v for k, v in values.items()}


def assert_in_force(in_force: dict[str, Any], values: dict[str, Any]) -> None:
    for key, value in values.items():
        assert in_force[key] == pytest.approx(value), key


BACKENDS = registry.names(registry.BACKENDS)


def test_every_key_has_a_non_default_value_or_a_reason() -> None:
    for spec in registry.BACKENDS:
        values = non_default(spec)
        assert set(values) | NO_ALTERNATIVE >= set(spec.option_names)
    assert LINEAR_SOLVERS[0] == "mumps"


@pytest.mark.parametrize("name", BACKENDS)
def test_options_reach_the_backend_through_run(name: str, tmp_path: Path) -> None:
    values = non_default(registry.backend(name))
    args = ["run", "--solver", name, "--quiet", "--out", str(tmp_path), "--set", "duration=0.2"]
    for key, value in values.items():
        args += ["--set", f"solver.{key}={json.dumps(value)}"]
    assert main(args) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["solver"] == name
    assert_in_force(summary["solver_options"], values)


@pytest.mark.parametrize("name", BACKENDS)
def test_options_reach_the_backend_through_simulate(name: str) -> None:
    values = non_default(registry.backend(name))
    other = next(n for n in BACKENDS if n != name)  # the file names another backend
    scenario = load_scenario(
        "paper-square", duration=0.2, **{"solver.name": other}, **overrides(values)
    )
    result = simulate(scenario, solver=name)
    assert result.solver == name and result.scenario.solver.name == name
    assert_in_force(dict(result.solver_options), values)


@pytest.mark.parametrize("name", BACKENDS)
def test_options_reach_the_backend_through_compare_solvers(name: str) -> None:
    values = non_default(registry.backend(name))
    scenario = load_scenario("paper-square", duration=0.4, **overrides(values))
    comparison = compare_solvers(scenario, (name,), snapshots=1, source="pso")
    assert_in_force(dict(comparison.options[name]), values)


def test_compare_solvers_cli_builds_ipopt_with_max_iter(tmp_path: Path) -> None:
    args = ["compare-solvers", "--solvers", "ipopt", "--snapshots", "1", "--quiet"]
    args += ["--out", str(tmp_path), "--set", "duration=0.4", "--set", "solver.max_iter=50"]
    assert main(args) == 0
    options = json.loads((tmp_path / "options.json").read_text())
    assert options["ipopt"]["max_iter"] == 50


GRADIENT = {"ipopt", "ipopt-ms", "sqp", "fatrop", "uno"}
"""The deterministic backends: CasADi's NLP solvers."""


def test_make_and_lookup_read_the_registry() -> None:
    assert solvers.available() == BACKENDS
    with pytest.raises(ScenarioError, match="available: " + ", ".join(BACKENDS)):
        solvers.spec("nope")
    for spec in registry.BACKENDS:
        assert spec.description and callable(spec.load())
        assert spec.stochastic == (spec.name not in GRADIENT)


def test_a_typo_in_the_solver_table_is_an_error() -> None:
    with pytest.raises(ScenarioError, match=r"solver\.generationz: unknown key"):
        load_scenario("paper-square", **{"solver.generationz": 3})
    with pytest.raises(ScenarioError, match=r"solver\.max_iter: must be an integer in 1\.\.10000"):
        load_scenario("paper-square", **{"solver.max_iter": 0})  # checked though unnamed
