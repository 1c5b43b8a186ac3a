"""RHPSO baseline: Lee & Myung (2015) as the paper describes it.

The 2015 text is not at hand; this is what the paper (Sections 3.2–3.3) says of it, and
what is implemented:

1. **Rejection of colliding particles.** A particle whose predicted trajectory comes
   within d_safe of another vehicle's broadcast position at any step m = 1..M is
   rejected through the penalty: the swarm ranks particles by the one shared cost of
   Eq. 10, which charges δt·P for every such step (so a crossing particle costs at
   least δt·P more than without the neighbour). Nothing is repaired.
2. **Angular-velocity repair** ("a method to repair particles … by adjusting angular
   velocities", Lee et al. 2015): before evaluation every particle's yaw rates are
   shifted by the same amount Δψ/(Mδt), Δψ = wrap(ψ_jd(T) − ψ^M), which drives the
   terminal heading error to zero under the Euler prediction, then clipped to
   ±ω_max (a clipped particle keeps a residual). Repaired particles replace the
   originals in the swarm. Speeds are not adjusted, which is the limitation the paper
   names ("it is difficult to adjust both linear and angular velocities").

Initialisation is uniform, as for ``pso``. The reported cost is the shared cost (with
``objective = "tracking"`` the ranking leaves the penalty out, so nothing rejects
colliding particles any more).
"""

from __future__ import annotations

import casadi as ca

from rhc_toolbox.config.options import RHPSOOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.swarm import Mode, Repair, SwarmBackend, SwarmFunctions, ranking
from rhc_toolbox.world import model


def heading_repair_function(problem: RHCProblem) -> ca.Function:
    """(z, p) → z with yaw rates shifted to zero the terminal heading error, clipped."""
    sym, s = problem.symbols, problem.settings
    M, dt = s.horizon, s.dt
    delta = model.wrap_angle(sym.eta_d[2, M] - sym.etas[M][2])
    w = sym.z[M:] + delta / (M * dt)
    w = ca.fmin(ca.fmax(w, -s.omega_max), s.omega_max)
    return ca.Function(
        "heading_repair", [sym.z, sym.p], [ca.vertcat(sym.z[:M], w)], ["z", "p"], ["z_repaired"]
    )


class RHPSOSolver(SwarmBackend):
    """RHPSO: rejection of colliding particles and yaw-rate repair (see module doc)."""

    name = "rhpso"

    def __init__(self, problem: RHCProblem, options: RHPSOOptions | None = None) -> None:
        opts = options or RHPSOOptions()
        functions = SwarmFunctions(
            Mode.REPAIR_ALL,
            ranking(problem, opts, with_count=True),
            repair=heading_repair_function(problem),
        )
        self.use_repair = Repair.RANKED if opts.heading_repair else Repair.OFF
        super().__init__(problem, opts, functions)
