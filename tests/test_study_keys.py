"""A bundled study's cell keys — and so its runs' seeds and its stored runs — do not move
when the toolbox grows: tests/data/study_keys.json records them. A new solver option
must enter ``KEY_NEUTRAL_SOLVER_OPTIONS`` at the value every earlier run had, or every
study of that backend silently runs other seeds (this happened once: the two Alg. 3
interventions of issue 33 moved every smc-pso cell until they were made key-neutral)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rhc_toolbox.experiments.studyfile import (
    KEY_NEUTRAL_SOLVER_OPTIONS,
    bundled_studies,
    read_study,
)
from rhc_toolbox.scenarios import load_scenario

RECORDED = json.loads((Path(__file__).parent / "data" / "study_keys.json").read_text())


def test_every_bundled_study_has_recorded_keys() -> None:
    assert sorted(RECORDED) == sorted(bundled_studies())


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_a_bundled_studys_cell_keys_are_the_recorded_ones(name: str) -> None:
    keys = sorted(c.key for c in read_study(name).cells(quick=False))
    assert keys == RECORDED[name]


def test_every_key_neutral_option_is_at_its_default_in_the_bundled_scenarios() -> None:
    """The neutral value is the one a scenario gets when it does not set the option."""
    for backend in ("smc-pso", "rhpso", "pso"):
        options = load_scenario("paper-square", **{"solver.name": backend}).solver.options
        for name, neutral in KEY_NEUTRAL_SOLVER_OPTIONS.items():
            if hasattr(options, name):
                assert getattr(options, name) == neutral, (backend, name)
