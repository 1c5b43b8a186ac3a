"""The lane code of :mod:`rhc_toolbox.control.simd`: its trigonometry against the C library
(numpy), the problem's costs against CasADi's own evaluation, the operations it refuses,
and the swarm driver that ranks particles with it."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox import solvers
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.control.simd import (
    LaneFunction,
    UnsupportedOperationError,
    lane_source,
    lane_width,
)
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.fleet import initial_snapshot
from tests.helpers import straight_params

x_sym = ca.SX.sym("z", 1)
p_sym = ca.SX.sym("p", 1)
TRIG = ca.Function("trig_pair", [x_sym, p_sym], [ca.sin(x_sym), ca.cos(x_sym)])


@pytest.fixture(scope="module")
def trig() -> LaneFunction:
    lanes = LaneFunction.build(TRIG)
    assert lanes is not None
    return lanes


@pytest.fixture(scope="module")
def paper() -> RHCProblem:
    return RHCProblem.from_scenario(load_scenario("paper-square"))


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| in units of the last place of b (0 where both are equal, NaN included)."""
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    return np.where(same, 0.0, np.abs(a - b) / np.spacing(np.abs(b) + np.finfo(float).tiny))


def test_trig_is_within_two_ulp_of_the_c_library(trig: LaneFunction) -> None:
    x = np.concatenate(
        [
            np.linspace(-60.0, 60.0, 40_001),
            np.pi / 4 * np.arange(-200, 201),  # quadrant boundaries
            [0.0, -0.0, 1e-300, -1e-300, 5e-324, 99_999.0, -99_999.0],
        ]
    )
    s, c = trig(x[:, None], [0.0])
    assert ulps(s, np.sin(x)).max() <= 2
    assert ulps(c, np.cos(x)).max() <= 2
    assert np.signbit(s[x == 0]).tolist() == np.signbit(x[x == 0]).tolist()


def test_trig_outside_the_fast_range_is_the_c_library(trig: LaneFunction) -> None:
    x = np.array([1e5, -3e7, 1e300, np.inf, -np.inf, np.nan, 2.5, 1e6, 7.0])
    s, c = trig(x[:, None], [0.0])
    big = ~(np.abs(x) < 1e5)
    with np.errstate(invalid="ignore"):  # sin(±inf) is NaN
        np.testing.assert_array_equal(s[big], np.sin(x[big]))
        np.testing.assert_array_equal(c[big], np.cos(x[big]))
    assert ulps(s[~big], np.sin(x[~big])).max() <= 2  # the block's other lanes


@pytest.fixture(scope="module")
def paper_lanes(paper: RHCProblem) -> LaneFunction:
    lanes = LaneFunction.build(paper.cost_and_count)
    assert lanes is not None
    return lanes


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30))
def test_lane_costs_equal_casadi_on_random_particles(
    paper: RHCProblem, paper_lanes: LaneFunction, seed: int, n: int
) -> None:
    """Any particle count (short last blocks), inputs inside and far outside the box."""
    rng = np.random.default_rng(seed)
    p = paper.pack(initial_snapshot(load_scenario("paper-square")))
    span = paper.upper - paper.lower
    Z = paper.lower - span + 3 * span * rng.random((n, paper.n_z))
    J, count = paper_lanes(Z, p)
    ref_J, ref_n = (np.asarray(o).ravel() for o in paper.cost_and_count.map(n)(Z.T, p))
    np.testing.assert_allclose(J, ref_J, rtol=1e-13)
    np.testing.assert_array_equal(count, ref_n)


def test_shared_only_instructions_run_as_scalars_and_agree() -> None:
    """Operations on the shared input alone (cos of a parameter, fmin, comparisons,
    if_else) and NaN handling of fmin/fmax, against CasADi's virtual machine."""
    z, p = ca.SX.sym("z", 2), ca.SX.sym("p", 3)
    outs = [
        ca.cos(p[0]) * z[0] + ca.sin(p[1]),
        ca.fmin(z[0], p[2]) + ca.fmax(z[1], p[2]),
        ca.if_else(z[0] < p[0], z[1] ** 2, 2 * z[1]) + ca.if_else(p[1] <= p[0], 1, -1),
        ca.ceil(z[0] / 2) - ca.floor(z[1]) + ca.fabs(z[0]) + ca.sqrt(ca.fabs(z[1])),
        -z[0] / (p[1] + 3) - (z[0] == p[0]) + (z[1] != p[2]),
        ca.logic_and(z[0] > 0, z[1] > 0) + ca.logic_or(z[0] > 1, p[0] > 1) + ca.logic_not(z[1] > 0),
        ca.exp(z[0] / 4) + ca.atan2(z[1], z[0]) + ca.exp(p[1]) + ca.tanh(z[1]),
    ]
    f = ca.Function("mixed", [z, p], outs)
    lanes = LaneFunction.build(f)
    assert lanes is not None
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(19, 2)) * 5
    Z[3, 0] = np.nan
    Z[4, 0] = 0.25  # equal to p[0]
    P = np.array([0.25, -1.5, 0.5])
    got = lanes(Z, P)
    want = [np.asarray(o).ravel() for o in f.map(19)(Z.T, P)]
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)


def test_unsupported_operations_and_shapes_are_refused() -> None:
    z, p = ca.SX.sym("z", 2), ca.SX.sym("p", 1)
    with pytest.raises(UnsupportedOperationError, match="OP_ERFINV"):
        lane_source(ca.Function("inverse", [z, p], [ca.erfinv(z[0])]), "f")
    with pytest.raises(ValueError, match="not dense"):
        lane_source(ca.Function("sparse", [z, p], [ca.SX(ca.Sparsity.diag(2))]), "f")
    zm, pm = ca.MX.sym("z", 2), ca.MX.sym("p", 1)
    with pytest.raises(ValueError, match="SX Function"):
        lane_source(ca.Function("mx", [zm, pm], [ca.sumsqr(zm)]), "f")


def test_vector_outputs_are_row_major_per_particle() -> None:
    z, p = ca.SX.sym("z", 3), ca.SX.sym("p", 2)
    f = ca.Function("vec", [z, p], [ca.vertcat(z[0] * p[0], ca.cos(z[1]), z[2] - p[1]), z[0]])
    lanes = LaneFunction.build(f)
    assert lanes is not None
    Z = np.random.default_rng(2).normal(size=(11, 3))
    vec, first = lanes(Z, [2.0, 0.5])
    assert vec.shape == (11, 3) and first.shape == (11,)
    np.testing.assert_allclose(vec, np.asarray(f.map(11)(Z.T, [2.0, 0.5])[0]).T, rtol=1e-15)
    np.testing.assert_array_equal(first, Z[:, 0])


def test_lane_width_is_a_power_of_two() -> None:
    w = lane_width()
    assert w >= 1 and w & (w - 1) == 0


@pytest.mark.parametrize("name", ["pso", "rhpso", "smc-pso"])
def test_driver_ranks_with_the_shared_cost_for_short_blocks(paper: RHCProblem, name: str) -> None:
    """13 particles (one full block and a short one), colliding particles included: what
    the compiled driver ranks by equals the shared cost of the (repaired) particles."""
    backend = solvers.make(name, paper, particles=13, generations=2)
    assert backend.compiled  # type: ignore[attr-defined]
    params = straight_params(paper, others_far=False)
    others = params.others.copy()
    others[:, :, 0], others[:, :, 1] = 1.0, 1.5  # 1.5 m to the left of the path
    p = paper.pack(dataclasses.replace(params, others=others))
    rng = np.random.default_rng(4)
    X = paper.lower + (paper.upper - paper.lower) * rng.random((13, paper.n_z))
    counts = np.asarray(paper.collision_count.map(13)(X.T, p)).ravel()
    assert 0 < np.count_nonzero(counts) < 13  # some particles go through the repair
    costs, ranked = backend.particle_costs(X, p)  # type: ignore[attr-defined]
    shared = np.asarray(paper.cost.map(13)(ranked.T, p)).ravel()
    np.testing.assert_allclose(costs, shared, rtol=1e-13)
    if name == "smc-pso":  # the colliding ones were repaired, the others kept
        changed = np.any(ranked != X, axis=1)
        assert changed.any() and not changed[counts == 0].any()
