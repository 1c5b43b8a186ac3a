"""Independent oracles for the one symbolic RHC problem (rhc_toolbox/control/problem.py).

Every expected value is written out here from the paper's formulas as pinned in
DESIGN.md §3, never taken from other toolbox code: Eq. 1 (forward-Euler prediction
model), Eq. 3 (body-frame error, heading wrapped to (−π, π]), Eq. 5 (control split),
Eq. 10 (the discretised cost with the collision term of steps 1..M), Eq. 17 (the
decision vector) and Eq. 19 (terminal controller). No two of Q, R, γ, P, the gains, the
current components, the desired speeds or yaw rates are equal, the headings are away
from 0 and π/2 (and one heading error wraps), so a swapped pair, a dropped term or an
index off by one changes the answer. Parameter layouts are checked by reading back
values placed by hand. The CasADi Functions are evaluated directly (no compiled code).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import ForecastConfig, VortexConfig
from rhc_toolbox.control.problem import (
    BatchEvaluator,
    BufferedFunction,
    ProblemParameters,
    ProblemSettings,
    RHCProblem,
    map_particles,
)
from tests.helpers import asymmetric_settings

Q = (0.3, 0.2, 0.05)
R = (0.04, 0.07)
GAMMA = 1.6
DT = 0.3
PENALTY = 40.0
D_SAFE = 1.4


# -- the formulas, by hand ---------------------------------------------------------------


def euler(eta: np.ndarray, u: float, w: float, c: np.ndarray, dt: float = DT) -> np.ndarray:
    """Eq. 1 with zero sway, one forward-Euler step (the prediction model)."""
    x, y, psi = eta
    return np.array(
        [x + dt * (u * math.cos(psi) + c[0]), y + dt * (u * math.sin(psi) + c[1]), psi + dt * w]
    )


def body_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Eq. 3: R(ψ)ᵀ(η_d − η), the heading error wrapped to (−π, π]."""
    x, y, psi = eta
    dx, dy = eta_d[0] - x, eta_d[1] - y
    e_psi = math.remainder(eta_d[2] - psi, 2 * math.pi)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * dx + s * dy, -s * dx + c * dy, e_psi])


def input_error(u, w, psi, psi_e, u_d, w_d, c) -> np.ndarray:  # noqa: ANN001
    """Eq. 5: u_e = u − u_d cos ψ_e + V̂_c·(cos ψ, sin ψ), ω_e = ω − ω_d."""
    return np.array([u - u_d * math.cos(psi_e) + c[0] * math.cos(psi) + c[1] * math.sin(psi),
                     w - w_d])  # fmt: skip


def settings(horizon: int, n_others: int, **changes: object) -> ProblemSettings:
    return asymmetric_settings(
        horizon=horizon,
        dt=DT,
        gamma=GAMMA,
        Q=Q,
        R=R,
        collision_penalty=PENALTY,
        d_safe=D_SAFE,
        n_others=n_others,
        **changes,
    )


# a plan for up to M = 3: headings near 2.2 rad (second quadrant), turning inputs
ETA0 = np.array([0.4, -0.3, 2.2])
U = np.array([1.1, 0.8, 0.6])
W = np.array([0.3, -0.4, 0.5])
CURRENT = np.array([0.15, -0.08])
# the desired heading −3.0 at step 1 is 2π away from the vehicle's: its error wraps
ETA_D = np.array([[-0.5, 0.6, 2.6], [-0.7, 0.8, -3.0], [-0.9, 1.1, -2.8], [-1.2, 1.3, 2.9]])
U_D = np.array([0.5, 0.6, 0.55, 0.65])
OMEGA_D = np.array([0.2, -0.1, 0.15])
NEAR = np.array([0.6, -0.8])  # 1.0 m away: inside d_safe
FAR = np.array([5.0, 4.0])


def hand_plan(M: int, n_o: int, close: set[tuple[int, int]]):  # noqa: ANN201
    """The plan's rollout, errors, input errors and cost by hand (Eq. 1, 3, 5, 10).
    Other vehicle i sits 1 m from the predicted position at step m when (i, m) is in
    ``close``, else > 6 m away; at step 0 they are all close (never charged)."""
    etas = [ETA0]
    for m in range(M):
        etas.append(euler(etas[-1], U[m], W[m], CURRENT))
    errors = [body_error(etas[m], ETA_D[m]) for m in range(M + 1)]
    inputs = [
        input_error(U[m], W[m], etas[m][2], errors[m][2], U_D[m], OMEGA_D[m], CURRENT)
        for m in range(M)
    ]
    others = np.zeros((n_o, M + 1, 2))
    for i in range(n_o):
        for m in range(M + 1):
            near = m == 0 or (i, m) in close
            others[i, m] = etas[m][:2] + (NEAR if near else FAR + i)
    running = sum(
        errors[m] @ np.diag(Q) @ errors[m] + inputs[m] @ np.diag(R) @ inputs[m] for m in range(M)
    )
    tracking = 0.5 * GAMMA * errors[M] @ errors[M] + DT * running
    h = [float(any((i, m) in close for i in range(n_o))) for m in range(1, M + 1)]
    margins = [
        float(np.sum((etas[m][:2] - others[i, m]) ** 2) - D_SAFE**2)
        for m in range(1, M + 1)
        for i in range(n_o)
    ]
    params = ProblemParameters(
        eta0=ETA0,
        eta_d=ETA_D[: M + 1],
        u_d=U_D[: M + 1],
        omega_d=OMEGA_D[:M],
        current=CURRENT,
        others=others,
    )
    z = np.concatenate([U[:M], W[:M]])
    return params, z, etas, errors, inputs, tracking, h, margins


CASES = [
    (3, 2, {(0, 3), (1, 2)}),  # N = 3: the last step and a middle one charged
    (1, 0, set()),  # horizon 1, a single vehicle
    (2, 1, {(0, 1)}),  # N = 2, step 1 charged, the last (M = 2) not
    (3, 3, {(2, 3)}),  # N = 4, only the last vehicle at the last step
]


@pytest.mark.parametrize(("M", "n_o", "close"), CASES)
def test_cost_terms_of_a_hand_computed_plan(M: int, n_o: int, close: set) -> None:
    """Oracle: Eq. 10 by hand, J = (γ/2)|η_e^M|² + Σ_{m<M} δt(η_eᵐᵀQη_eᵐ + u_eᵐᵀRu_eᵐ)
    + δt·P·Σ_{m=1}^{M} h^m, with the rollout of Eq. 1, errors of Eq. 3 and Eq. 5, h^m = 1
    when any other vehicle is strictly closer than d_safe at step m (not step 0), the
    margins |p^m − o_i^m|² − d_safe² m-major, and [y_e^M, x_e^M] for Ω (Eq. 22)."""
    problem = RHCProblem(settings(M, n_o))
    params, z, etas, errors, inputs, tracking, h, margins = hand_plan(M, n_o, close)
    p = problem.pack(params)
    exact = {"rtol": 0, "atol": 1e-13}
    np.testing.assert_allclose(np.asarray(problem.rollout(z, p)).T, etas, **exact)
    np.testing.assert_allclose(problem.trajectory(z, p), etas, **exact)
    np.testing.assert_allclose(np.asarray(problem.errors(z, p)).T, errors, **exact)
    assert abs(errors[1][2]) < 1.2  # the wrapped heading error of step 1
    got_inputs = np.asarray(problem.input_errors(z, p)).T
    np.testing.assert_allclose(got_inputs, inputs, **exact)
    cost = tracking + DT * PENALTY * sum(h)
    assert float(problem.tracking_cost(z, p)) == pytest.approx(tracking, abs=1e-12)
    assert float(problem.cost(z, p)) == pytest.approx(cost, abs=1e-12)
    assert problem.evaluate_cost(z, p) == pytest.approx(cost, abs=1e-12)
    np.testing.assert_array_equal(np.asarray(problem.collision_indicator(z, p)).ravel(), h)
    assert float(problem.collision_count(z, p)) == sum(h)
    J, n = (float(v) for v in problem.cost_and_count(z, p))
    assert J == pytest.approx(cost, abs=1e-12) and n == sum(h)
    J, n = (float(v) for v in problem.tracking_and_count(z, p))
    assert J == pytest.approx(tracking, abs=1e-12) and n == sum(h)
    g = np.asarray(problem.collision_margins(z, p)).ravel()
    np.testing.assert_allclose(g, margins, rtol=0, atol=1e-12)
    r = np.asarray(problem.terminal_residuals(z, p)).ravel()
    np.testing.assert_allclose(r, [errors[M][1], errors[M][0]], **exact)
    # the same through the batch evaluator: two particles, the plan and the plan again
    Z = np.vstack([z, z])
    J2, n2 = problem.batch("cost_and_count", 2).evaluate(Z, p)
    np.testing.assert_allclose(J2, [cost, cost], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(n2, [sum(h), sum(h)])
    rolled = problem.batch("rollout", 2)(Z, p)
    assert rolled.shape == (2, 3 * (M + 1))
    np.testing.assert_allclose(rolled[1], np.ravel(etas), **exact)
