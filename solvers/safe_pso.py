"""safe-pso: a swarm RHC built not to collide (beyond the paper; issue 22).

What the mechanism study (``rhc-toolbox study mechanism``) shows is the starting point:
every collision is a failed pass at a formation switch, and the paper's method collides
after its repair has moved an intruding plan onto d_safe (zero penalty, so it wins the
ranking) with the intruder's first input kept; the step penalty of the one cost is flat
(a particle deep inside d_safe costs what a grazing one costs), so it cannot tell the
swarm which way is out. safe-pso keeps the conventional swarm (uniform particles, no
repair) and changes what it searches on, each ingredient an option that the
``safe-ablation`` study switches on and off:

- **graded clearance** (``clearance_weight``, ``margin_steps``): the search adds
  Σ_{m=1}^{M} Σ_i (max(0, d_c − |p^m − o_i^m|) / δ)², weighted so that one step that
  intrudes the full margin costs ``clearance_weight``·δt·P, where δ =
  ``margin_steps``·δt·u_max and d_c = d_safe + δ. δ is how far a neighbour can move off
  its broadcast in one step, so a plan keeps clear of where the neighbour may be, not
  only of where it said it would be; and the term grows with depth, so of two close
  particles the less deep one ranks better and the swarm is pulled apart from the
  neighbour rather than onto d_safe;
- **deepest intrusion first** (``clearance_first``, on): the plan's largest intrusion
  into d_c over its steps and neighbours, squared, is weighted by
  ``CLEARANCE_PRIORITY``·M on top, far above any tracking-cost difference: a plan that
  keeps the margin always ranks above one that does not, and among intruders the one
  whose worst step is shallowest. Without it, at a pattern switch, where the desired
  positions jump metres away and the tracking cost is of order 10³, the swarm traded
  clearance for tracking (an 8-vehicle run collided); with the sum alone ranked first
  it traded a long shallow intrusion for a brief deep one (two stopped vehicles
  drifting together both drove off at once, 0.85 m apart);
- **keep the plan** (``keep_plan``, on): the shifted previous plan joins the swarm (a
  warm start, whatever the scenario's ``warm_start`` says), so the avoidance planned at
  one step is the one flown at the next;
- **passing preference** (``starboard_weight``, ``starboard_range``; off by default): a
  neighbour predicted on the vehicle's starboard side within ``starboard_range``·d_safe
  costs up to ``starboard_weight``·δt·P per step (scaled by how near it is), the
  COLREG rules 14–15 preference for passing port to port, as a preference in the
  search, not a manoeuvre.

The search objective is one CasADi Function of (z, p) built from the problem's symbols
(the same rollout), compiled into the swarm driver and its lane code like the others;
the result is judged and reported by the one cost (``problem.cost``), like every
backend's.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from rhc_toolbox.config.options import CLEARANCE_PRIORITY, SafePSOOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.swarm import Mode, SwarmBackend, SwarmFunctions, ranking


def safe_objective(problem: RHCProblem, options: SafePSOOptions) -> ca.Function:
    """(z, p) → J_search: the one cost (its tracking part with ``objective =
    "tracking"``) plus the graded clearance and passing terms (see the module
    docstring); equal to ``problem.cost`` when both weights are 0."""
    sym, s = problem.symbols, problem.settings
    M, n_o, dt, P = s.horizon, s.n_others, s.dt, s.collision_penalty
    margin = options.margin_steps * dt * s.u_max
    clear_to = s.d_safe + margin
    reach = options.starboard_range * s.d_safe
    clearance: ca.SX = ca.SX(0)
    deepest: ca.SX = ca.SX(0)
    starboard: ca.SX = ca.SX(0)
    for m in range(1, M + 1):
        position, psi = sym.etas[m][:2], sym.etas[m][2]
        for i in range(n_o):
            offset = sym.other(i, m) - position
            distance = ca.sqrt(ca.sumsqr(offset) + 1e-12)
            if options.clearance_weight:
                depth = ca.fmax(0, clear_to - distance) / margin
                clearance += depth**2
                deepest = ca.fmax(deepest, depth)
            if options.starboard_weight:
                port = (ca.cos(psi) * offset[1] - ca.sin(psi) * offset[0]) / distance
                starboard += ca.fmax(0, -port) * ca.fmax(0, reach - distance) / reach
    base = ranking(problem, options, with_count=False)  # the one cost (or its tracking part)
    first = CLEARANCE_PRIORITY * M * deepest**2 if options.clearance_first else 0
    J = base(sym.z, sym.p) + dt * P * (
        options.clearance_weight * (first + clearance) + options.starboard_weight * starboard
    )
    return ca.Function("safe_cost", [sym.z, sym.p], [J], ["z", "p"], ["J"], {"cse": True})


class SafePSOSolver(SwarmBackend):
    """safe-pso: a uniform swarm ranking by the one cost plus graded clearance (and,
    optionally, a port-to-port passing preference), warm-started (see the module doc)."""

    name = "safe-pso"

    def __init__(self, problem: RHCProblem, options: SafePSOOptions | None = None) -> None:
        opts = options or SafePSOOptions()
        # the swarm core warm-starts on ``warm_start``: keep_plan turns it on as well
        core = dataclasses.replace(opts, warm_start=opts.warm_start or opts.keep_plan)
        super().__init__(problem, core, SwarmFunctions(Mode.PLAIN, safe_objective(problem, opts)))
        self.safe_options = opts
