"""Imperfect links between the vehicles (``[communication]``; issue 25).

Alg. 1's exchange is synchronous and perfect: at step k every vehicle uses every other
vehicle's prediction broadcast at step k − 1. :class:`Links` keeps, instead, what each
vehicle has actually *received*: a broadcast sent at step s reaches receiver j at step
s + 1 + delay unless it is lost on the link i → j; receiver j then holds sender i's latest
received prediction and the step it was sent, and believes i to be where that prediction,
shifted by its age k − s, puts it (extended at constant velocity past its end). A vehicle
always knows its own last prediction. Losses are drawn per link at send time from the
run's own stream (spawned after the others, so the current, the noise and the solvers
draw what they drew before): independently with probability ``loss``, or from a
Gilbert–Elliott chain per link whose bad state loses every broadcast, with stationary loss
``loss`` and mean burst length ``burst`` (good → bad with probability loss / (burst·(1 −
loss)), bad → good with 1 / burst).
"""

from __future__ import annotations

from collections import deque

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import CommunicationConfig

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def shift_by(trajectories: FloatArray, age: IntArray, n_points: int) -> FloatArray:
    """Trajectories (..., M+1, d) advanced by ``age`` steps each (an integer array of the
    leading shape, ≥ 0): point m of the result is point m + age of the input, or past its
    end its last point plus (m + age − M) times its last step. Shape (..., n_points, d).

    At age 1 this is :func:`rhc_toolbox.world.formation.shift_trajectories`' formula.
    """
    M = trajectories.shape[-2] - 1
    m = np.arange(n_points)
    index = age[..., None] + m  # (..., n_points)
    inside = np.minimum(index, M)
    out = np.take_along_axis(trajectories, inside[..., None], axis=-2)
    if M >= 1:
        step = trajectories[..., M, :] - trajectories[..., M - 1, :]
    else:
        step = np.zeros_like(trajectories[..., M, :])
    beyond = np.maximum(index - M, 0)[..., None]
    out = np.where(beyond > 0, trajectories[..., M, None, :] + beyond * step[..., None, :], out)
    return np.asarray(out, dtype=np.float64)


class Links:
    """What every vehicle has received of the others' broadcasts (see the module doc).

    Parameters
    ----------
    config
        The scenario's ``[communication]`` table.
    n_vehicles
        N.
    """

    def __init__(self, config: CommunicationConfig, n_vehicles: int) -> None:
        self.config = config
        self.n = n_vehicles
        self._in_flight: deque[tuple[int, FloatArray, npt.NDArray[np.bool_]]] = deque()
        self.held = np.zeros((n_vehicles, n_vehicles, 1, 3))
        self.sent = np.full((n_vehicles, n_vehicles), -1, dtype=np.int64)
        self._bad = np.zeros((n_vehicles, n_vehicles), dtype=bool)
        self._rng = np.random.default_rng(0)
        self.received = 0
        self.lost = 0

    def reset(self, broadcasts: FloatArray, rng: np.random.Generator) -> None:
        """A run's start: every vehicle believed to hold the initial predictions
        ``broadcasts`` (N, M+1, 3), as sent at step −1; nothing in flight."""
        N = self.n
        self.held = np.repeat(broadcasts[None], N, axis=0).copy()  # (receiver, sender, …)
        self.sent = np.full((N, N), -1, dtype=np.int64)
        self._in_flight.clear()
        self._rng = rng
        self.received = self.lost = 0
        # Gilbert–Elliott: each link starts in its stationary distribution
        loss = self.config.loss
        self._bad = (
            self._rng.random((N, N)) < loss
            if self.config.model == "gilbert-elliott"
            else np.zeros((N, N), dtype=bool)
        )

    def _losses(self) -> npt.NDArray[np.bool_]:
        """Which links lose the broadcast sent now ((receiver, sender), the diagonal never)."""
        N, c = self.n, self.config
        if c.model == "gilbert-elliott":
            u = self._rng.random((N, N))
            enter = c.loss / (c.burst * (1 - c.loss))
            self._bad = np.where(self._bad, u >= 1 / c.burst, u < enter)
            lost = self._bad.copy()
        else:
            lost = self._rng.random((N, N)) < c.loss
        np.fill_diagonal(lost, False)
        return lost

    def send(self, k: int, broadcasts: FloatArray) -> None:
        """Every vehicle broadcasts its prediction (N, M+1, 3) at step ``k``."""
        lost = self._losses()
        self._in_flight.append((k, broadcasts.copy(), lost))
        self.lost += int(lost.sum())

    def beliefs(self, k: int, n_points: int) -> tuple[FloatArray, IntArray]:
        """At step ``k``: the positions every receiver believes every vehicle to have at
        steps 0..n_points−1 ((receiver, sender, n_points, 2)) and the ages of the
        predictions they come from ((receiver, sender), steps)."""
        delay = self.config.delay
        while self._in_flight and self._in_flight[0][0] <= k - 1 - delay:
            s, broadcasts, lost = self._in_flight.popleft()
            arrived = ~lost
            receivers, senders = np.nonzero(arrived)
            self.held[receivers, senders] = broadcasts[senders]
            self.sent[receivers, senders] = s
            self.received += int(arrived.sum()) - self.n
        if self._in_flight:  # a vehicle knows its own latest prediction, delayed or not
            s, broadcasts, _ = self._in_flight[-1]
            own = np.arange(self.n)
            self.held[own, own] = broadcasts
            self.sent[own, own] = s
        age = k - self.sent
        return shift_by(self.held[..., :2], age, n_points), age
