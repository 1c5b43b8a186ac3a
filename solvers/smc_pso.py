"""The paper's SMC-PSO backend (Alg. 1 with Alg. 2 initialisation and Alg. 3 repair).

Per solve: the SMC initialisation of :mod:`rhc_toolbox.solvers.smc` (Eq. 26–27 and the
Eq. 19 last input) builds the initial swarm — compiled, in the same C call as the
generations (``rhc_smc_pso_run``, one xoshiro256** stream per solve), or, on the CasADi
virtual machine, the Python reference :class:`~rhc_toolbox.solvers.smc.SMCInitialiser`;
at every generation the collision check finds particles with predicted steps closer
than d_safe to another vehicle's broadcast position, and the repair of
:mod:`rhc_toolbox.solvers.collision` (Eq. 28) moves those waypoints out and re-fits the
inputs. The swarm ranks particles by the one shared cost
of Eq. 10 (``problem.cost_and_count``: δt·P per colliding step m = 1..M that remains),
evaluated on the repaired particle, so a particle pays the collision penalty only when
its repair would violate Eq. 12b–c. Repaired particles replace the originals.

Component wall times (ms) in the result, for the paper's Fig. 9:

- ``initialisation``: the SMC initialisation (Alg. 2; timed inside the C call when
  compiled);
- ``collision_check``: every generation's pass that evaluates each particle's cost and,
  from the same rollout, counts its predicted collisions (fused: the check itself costs
  next to nothing, so this component is mostly cost evaluation);
- ``repair``: Alg. 3 on the colliding particles and their re-evaluation;
- ``optimisation``: the rest, i.e. the PSO updates of Eq. 13 and bookkeeping.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.options import SMCPSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.smc import CompiledSMC, SMCInitialiser, penultimate_function
from rhc_toolbox.solvers.swarm import (
    Clock,
    Mode,
    Repair,
    SwarmBackend,
    SwarmFunctions,
    SwarmOutcome,
    ranking,
)


class SMCPSOSolver(SwarmBackend):
    """SMC-initialised, collision-repairing PSO (see module doc)."""

    name = "smc-pso"

    def __init__(self, problem: RHCProblem, options: SMCPSOOptions | None = None) -> None:
        opts = options or SMCPSOOptions()
        penultimate = penultimate_function(problem, opts)
        functions = SwarmFunctions(
            Mode.REPAIR_COLLIDING,
            ranking(problem, opts, with_count=True),
            repair=collision_repair_function(problem, opts.repair_margin, opts.repair_first_input),
            extra=((penultimate, opts.candidates), (penultimate, opts.particles)),
            initialise=penultimate,
        )
        if not opts.repair or problem.settings.n_others == 0:
            self.use_repair = Repair.OFF
        else:
            self.use_repair = Repair.RANKED if opts.rank_repaired else Repair.UNRANKED
        super().__init__(problem, opts, functions)
        self._smc = SMCInitialiser(
            problem,
            opts,
            self.evaluator(penultimate, opts.candidates),
            self.evaluator(penultimate, opts.particles),
        )
        self.smc_options = opts
        self.compiled_smc = (
            CompiledSMC(self.library, problem, opts) if self.library is not None else None
        )

    def initial_particles(
        self, params: ProblemParameters, p: FloatArray, rng: np.random.Generator, clock: Clock
    ) -> FloatArray:
        """Alg. 2: SMC-initialised particles."""
        with clock.time("initialisation"):
            return self._smc(params, p, rng)

    def run_compiled(
        self,
        params: ProblemParameters,
        p: FloatArray,
        warm: FloatArray | None,
        rng: np.random.Generator,
        clock: Clock,
        history: FloatArray | None = None,
    ) -> tuple[SwarmOutcome, FloatArray]:
        """Alg. 2 and the generations in one C call, seeded from ``rng`` (``history``, if
        given, receives the best cost per generation)."""
        assert self.compiled_smc is not None
        _, seed = self.compiled_start(params, p, warm, rng, clock)
        if history is not None:
            self._initial_X = self.fleet_initial_particles(self._initial_X, p, seed, warm)
        return self.compiled_smc.run(p, warm, self.options, seed, self.use_repair, history)

    def fleet_initial_particles(
        self, X: FloatArray, p: FloatArray, seed: int, warm: FloatArray | None
    ) -> FloatArray:
        """The initial swarm the C solve seeded with ``seed`` draws (Alg. 2 first in its
        stream: ``rhc_smc_initialise`` with the same seed gives the same particles), with
        ``warm`` as particle 0; for the diagnostics only (the solve draws its own)."""
        assert self.compiled_smc is not None
        X0 = self.compiled_smc.initialise(p, seed)
        if warm is not None:
            X0[0] = warm
        return X0

    def compiled_start(
        self,
        params: ProblemParameters,
        p: FloatArray,
        warm: FloatArray | None,
        rng: np.random.Generator,
        clock: Clock,
    ) -> tuple[FloatArray | None, int]:
        """Only the driver's seed: Alg. 2 draws its candidates in C."""
        return None, int(rng.integers(2**63))

    def _fleet_run(
        self, X: FloatArray, P: FloatArray, seeds: npt.NDArray[np.uint64], warms: FloatArray,
        has_warm: npt.NDArray[np.int32], history: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
        """The fleet call with Alg. 2 in C (candidates, rounds, jitter of the options)."""
        assert self.fleet is not None
        o, problem = self.smc_options, self.problem
        return self.fleet.run(
            X, P, seeds, problem.lower, problem.upper, self.options, self.use_repair,
            (o.candidates, o.smc_iterations, o.jitter), warms, has_warm, history,
        )  # fmt: skip

    def repair(self, X: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Alg. 3 on particles ``X``: (repaired copies, 1 where unrepairable)."""
        assert self._repair is not None
        repaired, flag, _, _ = self._repair.evaluate(X, p)
        return repaired, flag
