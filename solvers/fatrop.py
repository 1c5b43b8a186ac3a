"""``fatrop``: the structure-exploiting interior point for optimal control (Vanroye et
al. 2023), CasADi's fatrop plugin, on the multiple-shooting NLP (beyond the paper;
issue 23).

fatrop needs the stage structure: the multiple-shooting transcription lists variables
and constraints in stage order with the gap-closing rows flagged as equalities, and the
plugin's ``structure_detection = "auto"`` reads the stages from them. fatrop reports no
objective per iteration through CasADi, so the diagnostics' history is the objective at
the start and at the answer.
"""

from __future__ import annotations

from typing import Any

from rhc_toolbox.config.options import FatropOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.nlp import NLPBackend


class FatropSolver(NLPBackend[FatropOptions]):
    """fatrop on the multiple-shooting transcription (see the module doc)."""

    name = "fatrop"
    plugin = "fatrop"
    transcription = "multiple"

    def __init__(self, problem: RHCProblem, options: FatropOptions | None = None) -> None:
        super().__init__(problem, options or FatropOptions())

    def plugin_options(self) -> dict[str, Any]:
        o = self.options
        return {
            "structure_detection": "auto",
            "equality": list(self.nlp.equality),
            "fatrop": {"max_iter": o.max_iter, "tol": o.tol, "print_level": 0},
        }
