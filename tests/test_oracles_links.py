"""Oracles for the imperfect links (``sim/links.py``): the step at which a broadcast
arrives at every delay, what each receiver holds and believes at every step, the plan
ages, the counters, losses on deterministic edges, and the ``plan_age`` a run reports,
at N ≠ 4.

The contract (the module docstring and ``CommunicationConfig``'s): a broadcast sent at
step s reaches receiver j at step s + 1 + delay unless it is lost on the link i → j; j
then holds i's latest received prediction and the step it was sent, and believes i to
be where that prediction shifted by its age k − s puts it, extended at constant velocity
(its *last* step) past its end; a vehicle always knows its own last prediction.

Loss draws: the tests that lose broadcasts feed the links a stub stream of chosen
uniforms instead of a seeded generator, one (N, N) array per draw, and pin the module's
convention (``_losses``: a broadcast on link (receiver, sender) is lost when its uniform
is below the probability, never on the diagonal; Gilbert–Elliott draws once at reset for
the stationary start, then once per broadcast: bad stays bad when u ≥ 1/burst, good turns
bad when u < loss/(burst(1 − loss))), so each outcome is known by hand."""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config.scenario import CommunicationConfig
from rhc_toolbox.sim.links import Links

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
M = 3  # the broadcasts' horizon: points m = 0..3


def broadcast(s: int, n: int) -> FloatArray:
    """A recognisable broadcast of step s (n, M+1, 3): vehicle i's point m at x = 100 s +
    10 i + m², y = s − 0.5 i + 0.25 m. Its steps along x grow (1, 3, 5), so the extension
    past the end (with the *last* step, 5) differs from any other step's."""
    out = np.zeros((n, M + 1, 3))
    i, m = np.arange(n)[:, None], np.arange(M + 1)[None, :]
    out[..., 0] = 100 * s + 10 * i + m**2
    out[..., 1] = s - 0.5 * i + 0.25 * m
    return out


def believed(s: int, i: int, age: int, n_points: int) -> FloatArray:
    """Vehicle i's prediction of step s advanced by ``age`` steps, by hand: point m is
    point m + age while m + age ≤ 3, else point 3 plus (m + age − 3) last steps (5, 0.25)."""
    out = np.zeros((n_points, 2))
    for m in range(n_points):
        j = m + age
        if j <= M:
            out[m] = [100 * s + 10 * i + j**2, s - 0.5 * i + 0.25 * j]
        else:
            out[m] = [100 * s + 10 * i + 9 + 5 * (j - M), s - 0.5 * i + 0.75 + 0.25 * (j - M)]
    return out


class FixedDraws:
    """A stand-in for the links' stream: :meth:`random` returns the next given array."""

    def __init__(self, draws: list[FloatArray]) -> None:
        self.draws = draws  # consumed in place: a test can check that all were drawn

    def random(self, shape: tuple[int, int]) -> FloatArray:
        out = self.draws.pop(0)
        assert out.shape == shape
        return out


def stub(draws: list[FloatArray]) -> np.random.Generator:
    return cast(np.random.Generator, FixedDraws(draws))


# every delay's table of ages of another vehicle's plan at k = 0..9, by hand: the newest
# broadcast received at step k was sent at max(k − 1 − delay, −1), the initial one at −1
AGES = {
    0: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    1: [1, 2, 2, 2, 2, 2, 2, 2, 2, 2],
    2: [1, 2, 3, 3, 3, 3, 3, 3, 3, 3],
    3: [1, 2, 3, 4, 4, 4, 4, 4, 4, 4],
    5: [1, 2, 3, 4, 5, 6, 6, 6, 6, 6],
}


@pytest.mark.parametrize("n", [3, 5])
@pytest.mark.parametrize("delay", sorted(AGES))
def test_every_delay_arrives_at_s_plus_one_plus_delay(delay: int, n: int) -> None:
    """N = 3 and 5, delay 0, 1, 2, 3, 5, perfect otherwise (loss 0): at every step k =
    0..9 the age of every other vehicle's plan is the table's (e.g. delay 5: the initial
    plan until k = 5, aged 1..6, then the broadcast of k − 6); each receiver holds that
    broadcast (``held``, ``sent``) and believes it shifted by its age (past the end by
    the last step); its own plan is always of k − 1 (age 1; at k = 0 the initial one).
    Received counts every arrival on an off-diagonal link: N(N − 1) per broadcast that
    has arrived, max(0, k − delay) of them at step k; nothing is lost."""
    links = Links(CommunicationConfig(delay=delay), n)
    links.reset(broadcast(-1, n), np.random.default_rng(0))
    for k in range(10):
        beliefs, age = links.beliefs(k, 5)
        a = AGES[delay][k]
        s_other, s_own = k - a, k - 1
        want_age = np.full((n, n), a)
        np.fill_diagonal(want_age, 1)
        np.testing.assert_array_equal(age, want_age)
        want_sent = np.full((n, n), s_other)
        np.fill_diagonal(want_sent, s_own)
        np.testing.assert_array_equal(links.sent, want_sent)
        for j in range(n):
            for i in range(n):
                s = s_own if i == j else s_other
                np.testing.assert_array_equal(links.held[j, i], broadcast(s, n)[i])
                np.testing.assert_allclose(beliefs[j, i], believed(s, i, k - s, 5), atol=1e-12)
        assert links.received == n * (n - 1) * max(0, k - delay)
        assert links.lost == 0
        links.send(k, broadcast(k, n))


def test_a_single_vehicle_holds_only_its_own_plan() -> None:
    """N = 1 at delay 2: no link, so nothing is received or lost; its own plan is always
    of the step before (age 1), the broadcast shifted by 1."""
    links = Links(CommunicationConfig(delay=2), 1)
    links.reset(broadcast(-1, 1), np.random.default_rng(0))
    for k in range(5):
        beliefs, age = links.beliefs(k, 4)
        assert beliefs.shape == (1, 1, 4, 2) and age.tolist() == [[1]]
        np.testing.assert_allclose(beliefs[0, 0], believed(k - 1, 0, 1, 4), atol=1e-12)
        links.send(k, broadcast(k, 1))
    assert (links.received, links.lost) == (0, 0)


def test_independent_losses_on_deterministic_links() -> None:
    """N = 3, loss = 0.3, delay 0; the uniforms (receiver, sender) of the four sends:

    - send 0: link 0←1 at 0.1 and 1←2 at 0.29 are lost (< 0.3); 0←2 at exactly 0.3 is not
      (the loss is u < loss); the diagonal at 0.0 is never lost;
    - send 1: all 0.5, nothing lost; send 2: all 0.2, every link lost; send 3: all 0.3.

    Step 1: receiver 0 still holds 1's initial plan (age 2), receiver 1 still 2's (age
    2), the rest are of step 0 (age 1); step 2: all of step 1; step 3: every other
    vehicle's of step 1 (age 2), its own of step 2; step 4: all of step 3. Lost: 2, 2, 8,
    8 after sends 0..3; received 4, 10, 10, 16."""
    u0 = np.array([[0.0, 0.1, 0.3], [0.9, 0.0, 0.29], [0.5, 0.7, 0.0]])
    draws = [u0, np.full((3, 3), 0.5), np.full((3, 3), 0.2), np.full((3, 3), 0.3)]
    links = Links(CommunicationConfig(loss=0.3), 3)
    links.reset(broadcast(-1, 3), stub(draws))
    ages = {
        0: [[1, 1, 1], [1, 1, 1], [1, 1, 1]],
        1: [[1, 2, 1], [1, 1, 2], [1, 1, 1]],
        2: [[1, 1, 1], [1, 1, 1], [1, 1, 1]],
        3: [[1, 2, 2], [2, 1, 2], [2, 2, 1]],
        4: [[1, 1, 1], [1, 1, 1], [1, 1, 1]],
    }
    counts = {1: (2, 4), 2: (2, 10), 3: (8, 10), 4: (8, 16)}
    for k in range(5):
        beliefs, age = links.beliefs(k, 4)
        np.testing.assert_array_equal(age, ages[k])
        if k in counts:
            assert (links.lost, links.received) == counts[k], k
        for j in range(3):
            for i in range(3):
                s = k - ages[k][j][i]
                np.testing.assert_allclose(beliefs[j, i], believed(s, i, k - s, 4), atol=1e-12)
        if k < 4:
            links.send(k, broadcast(k, 3))
    assert not draws  # one draw per send, none at reset


def test_gilbert_elliott_transitions_on_deterministic_links() -> None:
    """N = 2, loss = 0.2, burst = 4: good → bad when u < 0.2/(4·0.8) = 0.0625, bad → good
    when u < 1/4 (the bad state stays when u ≥ 0.25). The reset's draw puts link 0←1 in
    the bad state (0.1 < 0.2) and 1←0 in the good one (0.5). Then per send:

    - 0←1: 0.3 (stays bad: lost), 0.25 (on the bound: stays bad, lost), 0.2 (good:
      arrives), 0.0625 (on the bound: stays good), 0.06 (turns bad: lost), 0.9 (lost);
    - 1←0: 0.07 (stays good), 0.0624 (turns bad: lost), 0.24 (good again), 0.5, 0.5, 0.5.

    So the age of 1's plan at receiver 0 at steps 1..6 is 2, 3, 1, 1, 2, 3; of 0's at
    receiver 1: 1, 2, 1, 1, 1, 1. Lost: 5, received 7 of 12."""
    reset = np.array([[0.9, 0.1], [0.5, 0.9]])
    per_send = [(0.3, 0.07), (0.25, 0.0624), (0.2, 0.24), (0.0625, 0.5), (0.06, 0.5), (0.9, 0.5)]
    draws = [reset] + [np.array([[0.9, a], [b, 0.9]]) for a, b in per_send]
    config = CommunicationConfig(loss=0.2, model="gilbert-elliott", burst=4.0)
    links = Links(config, 2)
    links.reset(broadcast(-1, 2), stub(draws))
    got = []
    for k in range(7):
        _, age = links.beliefs(k, 2)
        got.append((int(age[0, 1]), int(age[1, 0])))
        if k < 6:
            links.send(k, broadcast(k, 2))
    assert got == [(1, 1), (2, 1), (3, 2), (1, 1), (1, 1), (2, 1), (3, 1)]
    assert (links.lost, links.received) == (5, 7)
    assert not draws


def test_losses_and_a_delay_together() -> None:
    """N = 3, delay 2, loss 0.3, every link lost at send 1 only (uniforms 0.1; 0.8 at the
    other sends): the broadcast of s arrives at s + 3, so at k = 3 the plans are of step
    0 (age 3), at k = 4 still of step 0 (the one of step 1 is lost: age 4), at k = 5 of
    step 2 (age 3); the own plan is of k − 1 throughout."""
    draws = [np.full((3, 3), 0.8), np.full((3, 3), 0.1)] + [np.full((3, 3), 0.8)] * 4
    links = Links(CommunicationConfig(delay=2, loss=0.3), 3)
    links.reset(broadcast(-1, 3), stub(draws))
    ages = []
    for k in range(6):
        _, age = links.beliefs(k, 2)
        assert (np.diag(age) == 1).all()
        ages.append(int(age[0, 2]))
        assert (age[~np.eye(3, dtype=bool)] == age[0, 2]).all()
        links.send(k, broadcast(k, 3))
    assert ages == [1, 2, 3, 3, 4, 3]
    assert links.lost == 6 and links.received == 2 * 6  # sends 0 and 2 arrived by k = 5


def test_a_run_reports_the_oldest_plan_its_solve_used(monkeypatch: pytest.MonkeyPatch) -> None:
    """The crossing scenario (N = 6) at delay 1, its links losing only the broadcasts of
    vehicle 6 (index 5) to vehicle 1 (index 0) sent at odd steps (``_losses`` replaced by
    that pattern). Every other plan is min(2, k + 1) steps old; vehicle 6's at vehicle
    1 is of the newest even s ≤ k − 2 (or the initial one): ages 1, 2, 2, 3, 2, 3, …
    ``plan_age`` is per step and vehicle the oldest plan of another vehicle: vehicle 1's
    row 1, 2, then 2 at even and 3 at odd steps; the others' 1, then 2. Over 12 steps the
    mean is (5·(1 + 11·2) + 1 + 2 + 5·2 + 5·3)/72 = 143/72 = 1.98611 and the max 3."""
    sends: list[int] = []

    def losses(self: Links) -> BoolArray:
        lost = np.zeros((self.n, self.n), dtype=bool)
        lost[0, 5] = len(sends) % 2 == 1
        sends.append(len(sends))
        return lost

    monkeypatch.setattr(Links, "_losses", losses)
    scenario = load_scenario(
        "crossing",
        duration=2.4,
        **{"communication.delay": 1, "solver.particles": 10, "solver.generations": 5},
    )
    run = simulate(scenario, solver="pso", seed=0)
    assert run.plan_age.shape == (12, 6) and len(sends) == 12
    first = [1, 2] + [2 if k % 2 == 0 else 3 for k in range(2, 12)]
    np.testing.assert_array_equal(run.plan_age[:, 0], first)
    np.testing.assert_array_equal(run.plan_age[:, 1:], [[1] * 5] + [[2] * 5] * 11)
    summary = run.summary()["plan_age"]
    assert summary["mean"] == pytest.approx(143 / 72, rel=1e-12)
    assert summary["max"] == 3
