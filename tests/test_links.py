"""Imperfect links (``[communication]``; issue 25, part 2): what each vehicle has
received, checked against broadcasts built by hand; loss statistics against the models'
closed forms; the paper's perfect links unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario, simulate
from rhc_toolbox.config.scenario import CommunicationConfig
from rhc_toolbox.sim.links import Links, shift_by
from rhc_toolbox.world.formation import shift_trajectories


def test_shift_by_one_is_the_fleets_shift_and_ages_extend_at_constant_velocity() -> None:
    rng = np.random.default_rng(0)
    traj = rng.normal(size=(3, 5, 2))  # M = 4
    np.testing.assert_array_equal(
        shift_by(traj, np.ones(3, dtype=np.int64), 6), shift_trajectories(traj, 6)
    )
    np.testing.assert_array_equal(shift_by(traj, np.zeros(3, dtype=np.int64), 5), traj)
    # age 3 of vehicle 0, by hand: points 3, 4, then 4 + 1·step, 4 + 2·step, ...
    out = shift_by(traj[:1], np.array([3]), 5)[0]
    step = traj[0, 4] - traj[0, 3]
    expected = [
        traj[0, 3],
        traj[0, 4],
        traj[0, 4] + step,
        traj[0, 4] + 2 * step,
        traj[0, 4] + 3 * step,
    ]
    np.testing.assert_allclose(out, expected)


def broadcast(k: int, n: int = 3, M: int = 2) -> np.ndarray:
    """A recognisable broadcast of step k: vehicle i's point m at x = 100k + 10i + m."""
    out = np.zeros((n, M + 1, 3))
    out[..., 0] = 100 * k + 10 * np.arange(n)[:, None] + np.arange(M + 1)[None, :]
    return out


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_a_delayed_broadcast_arrives_delay_steps_later_shifted_by_its_age(delay: int) -> None:
    links = Links(CommunicationConfig(delay=delay), 3)
    links.reset(broadcast(-1), np.random.default_rng(0))
    for k in range(8):
        beliefs, age = links.beliefs(k, 4)
        sent = max(k - 1 - delay, -1)  # the newest broadcast that can have arrived
        for j in range(3):
            for i in range(3):
                own = i == j and k >= 1
                s = k - 1 if own else sent
                assert age[j, i] == k - s
                x = 100 * s + 10 * i + np.arange(4) + (k - s)  # shifted by its age; step 1
                np.testing.assert_allclose(beliefs[j, i, :, 0], x)
        links.send(k, broadcast(k))


def test_a_lost_broadcast_leaves_the_older_plan_in_use() -> None:
    links = Links(CommunicationConfig(loss=0.5), 2)
    links.reset(broadcast(-1, 2), np.random.default_rng(3))
    last = np.full((2, 2), -1)
    for k in range(40):
        _, age = links.beliefs(k, 3)
        np.testing.assert_array_equal(age, k - last)
        assert age[0, 0] == age[1, 1] == 1 or k == 0  # its own plan, never lost
        links.send(k, broadcast(k, 2))
        lost = links._in_flight[-1][2]  # what this broadcast will lose, per link
        last = np.where(lost, last, k)
    assert links.lost > 0 and links.received > 0


@pytest.mark.parametrize(
    ("model", "loss", "burst"),
    [("independent", 0.3, 1.0), ("gilbert-elliott", 0.3, 4.0), ("gilbert-elliott", 0.1, 2.0)],
)
def test_loss_rates_and_bursts_match_their_models(model: str, loss: float, burst: float) -> None:
    """The stationary loss rate is ``loss``; Gilbert–Elliott's runs of losses are
    geometric with mean ``burst`` (independent: 1 / (1 − loss))."""
    links = Links(CommunicationConfig(loss=loss, model=model, burst=burst), 2)
    links.reset(broadcast(-1, 2), np.random.default_rng(11))
    lost = []
    for k in range(30_000):
        links.send(k, broadcast(0, 2))
        lost.append(links._in_flight.popleft()[2][0, 1])
    lost = np.array(lost)
    assert lost.mean() == pytest.approx(loss, abs=0.015)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    runs = edges[1::2] - edges[::2]
    expected = burst if model == "gilbert-elliott" else 1 / (1 - loss)
    assert runs.mean() == pytest.approx(expected, rel=0.06)


def test_perfect_links_are_the_papers_exchange_bit_for_bit() -> None:
    scenario = load_scenario("paper-square", duration=6.0)
    explicit = load_scenario(
        "paper-square", duration=6.0, **{"communication.delay": 0, "communication.loss": 0.0}
    )
    assert "communication" not in scenario.to_dict()  # keys and hashes as before
    assert explicit.to_dict() == scenario.to_dict()
    a = simulate(scenario, solver="pso", seed=4)
    b = simulate(explicit, solver="pso", seed=4)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.summary()["plan_age"] == {"mean": 1.0, "max": 1}


def test_lossy_links_change_only_what_the_vehicles_know() -> None:
    """The links draw from their own stream: the true current is the same run's; the
    plans in use are older, so the run differs."""
    base = simulate(load_scenario("paper-square", duration=10.0), solver="pso", seed=2)
    lossy = simulate(
        load_scenario("paper-square", duration=10.0, **{"communication.loss": 0.4}),
        solver="pso",
        seed=2,
    )
    np.testing.assert_array_equal(lossy.current_true, base.current_true)
    assert not np.array_equal(lossy.states, base.states)
    age = lossy.summary()["plan_age"]
    assert age["max"] >= 3 and age["mean"] > 1.2
    again = simulate(
        load_scenario("paper-square", duration=10.0, **{"communication.loss": 0.4}),
        solver="pso",
        seed=2,
    )
    np.testing.assert_array_equal(again.states, lossy.states)


def test_a_delay_ages_every_neighbours_plan_by_it() -> None:
    run = simulate(
        load_scenario("paper-square", duration=4.0, **{"communication.delay": 3}),
        solver="pso",
        seed=0,
    )
    np.testing.assert_array_equal(run.plan_age[:4], [[1] * 4, [2] * 4, [3] * 4, [4] * 4])
    assert (run.plan_age[4:] == 4).all()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"communication.delay": -1}, r"communication\.delay: must be an integer in 0\.\.50"),
        ({"communication.loss": 1.0}, r"communication\.loss: must be in \[0, 0\.95\]"),
        ({"communication.model": "bursty"}, r"communication\.model: must be one of"),
        (
            {"communication.burst": 3.0},
            r"communication\.burst: applies to model = 'gilbert-elliott'",
        ),
        (
            {"communication.model": "gilbert-elliott", "communication.loss": 0.6},
            r"communication\.burst: must be ≥ loss / \(1 − loss\) = 1\.5",
        ),
        ({"communication.latency": 1}, r"communication\.latency: unknown key"),
    ],
)
def test_bad_links_are_refused_at_load_time_naming_the_field(
    overrides: dict[str, object], message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper-square", **overrides)
