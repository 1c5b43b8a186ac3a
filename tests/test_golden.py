"""The golden runs: short paper-scenario runs of every backend (seed 3), one recording
per machine signature in ``tests/data/golden/<signature id>.npz``, recorded by
``tests/data/make_golden.py`` (its docstring says when each entry was recorded, and with
what).

What "bit for bit" promises, and where (issue 32). A run is reproduced bit for bit
(states, inputs and true current) on a machine whose float signature
(:func:`rhc_toolbox.control.machine.float_signature`: numpy's SIMD loops of the
transcendental functions, CPU features, C library, BLAS kernels, compiler and flags,
versions) equals the one its recording was made on: there the field seam, the batched
desired motion, the fleet-batched solves and the pruning must leave every bit as it was.
On another machine the last bits differ (numpy's AVX-512 ``sin``/``cos``/``arctan2``
round differently from the C library that an AVX2 machine runs), and the swarm runs
amplify one ulp into metres within seconds (measured: rhpso's 50 s run ends 6.6 m
away, every assertion below still holding), so there:

- the runs that do not amplify rounding (ipopt) agree with *every* recording, made on
  any machine, within :data:`PORTABLE_ATOL` (measured: 2.6e-13 between the Intel and the
  AMD recordings);
- every run is checked by what does not depend on rounding, computed from this
  machine's run with numpy written here (not the toolbox's metrics): every solve ok and
  no fallback, no pairwise distance below 2ρ = 1 m, e(t) of Eq. 29 falling from 2.56 at
  t = 0 (the initial poses are far from the formation) below 0.16 from 5 s on, jumping
  at the first corner (40 s) and back below 0.16 within 6 s (the 50 s ``_corner``
  entries), inputs within Eq. 12 and the true current within its band.

The file's ``meta`` records the casadi and numpy versions, whether the swarm backends ran
compiled C, and the signature. Where the swarms were recorded compiled and no C compiler
exists here, their entries skip: interpreted CasADi differs in the last bits. A failed
equality names the signature fields that differ.

Golden runs stay, but never alone: they fail on any change, right or wrong, so every
behaviour they cover is also pinned by a test with its own oracle (tests/test_oracles_*.py:
boundaries, asymmetric parameters, the PSO update, the estimators and Eq. 2 by hand).
Re-recording says what changed and why: ``python tests/data/make_golden.py [SOLVER ...]
--why "<reason>"`` refuses without a reason (exit code 2, nothing recorded), prints per
entry which arrays changed and by how much (largest absolute difference, number of
elements) against the old file before overwriting it, and appends the reason, the date
and the changed entries to the ``history`` of the file's ``meta``
(tests/test_golden_rerecord.py tests this without recording a run).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import casadi
import numpy as np
import numpy.typing as npt
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.control.codegen import find_compiler
from rhc_toolbox.control.machine import float_signature, signature_differences
from rhc_toolbox.sim.result import SimulationResult
from rhc_toolbox.solvers import SolveStatus

FloatArray = npt.NDArray[np.float64]

GOLDEN_DIR = Path(__file__).parent / "data" / "golden"
RECORDINGS = sorted(GOLDEN_DIR.glob("*.npz"))
FIELDS = {"states": "states", "inputs": "inputs", "current": "current_true"}
PORTABLE_ATOL = 1e-9
"""How far a portable run (one that does not amplify rounding) may lie from a recording
made on any machine: measured 2.6e-13 at most (ipopt, 50 s, Intel AVX-512 against AMD
AVX2), four orders below; a planted change of 1e-6 in a current moves it by 1e-6."""

# The paper scenario (DESIGN.md §4), written out here rather than read from the toolbox.
DT = 0.2  # δt (s)
N_VEHICLES = 4
TWO_RHO = 1.0  # 2ρ (m): a collision is a pairwise distance below this
U_MAX, OMEGA_MAX = 2.0, np.pi / 2  # Eq. 12b-c (u_min = 0)
SPEED_BAND = (0.4 * 0.85, 0.4 * 1.15)  # V_c = 0.4 m/s ± 15 %: also the clip range
DIRECTION_BAND_DEG = (45.0 * 0.9, 45.0 * 1.1)  # ψ_c = 45° ± 10 %
# P1 (single file), active 0-80 s: offsets in the path frame, vehicles 1..4 (0-based here)
P1 = np.array([[2.5, 0.0], [-2.5, 0.0], [7.5, 0.0], [-7.5, 0.0]])
NEIGHBORS = ((), (0,), (0,), (1,))  # N_1 = {}, N_2 = {1}, N_3 = {1}, N_4 = {2}
MU = (1.0, 1.0, 1.0, 1.0)
REFERENCE_SPEED = 0.5  # m/s along +x from (0, 0) at t = 0, then +y from (20, 0) at 40 s
FIRST_CORNER = 40.0
SECOND_CORNER = 80.0

# e(t): from the initial poses (far from the formation) e(0) = 2.5636 in every run
# (an rms position error of 5.7 m); from 5 s to 36 s, e(t) stays below E_SETTLED in
# every recorded run (measured peaks over t ∈ [5, 36] s: pso 0.1108, rhpso 0.1439,
# smc-pso 0.1301 (truth) and 0.1296 (kalman), ipopt 0.0984 over its 8 s; in the 50 s
# runs pso 0.1306, rhpso 0.1556, smc-pso 0.1301, ipopt 0.1266; e(4 s) is still
# 0.36-0.37). At the first corner (40 s) the offsets rotate with the reference heading,
# which moves the desired points by up to 7.5·√2 m: e(t) jumps above E_CORNER (measured
# 2.41-2.45 at t = 40 s) and is back below E_SETTLED from 46 s on (measured peaks over
# [46, 50] s: pso 0.1195, rhpso 0.0809, smc-pso 0.1247, ipopt 0.0816).
E_INITIAL = 2.5636
SETTLED_FROM, SETTLED_UNTIL = 5.0, 36.0  # s
E_SETTLED = 0.16  # an rms position error of 0.36 m
E_CORNER = 2.0
RECOVERED_FROM = 46.0  # s: 6 s after the corner


@dataclass(frozen=True)
class Entry:
    """One recorded run and what it shows.

    Attributes
    ----------
    solver, estimator, duration
        How the run is made: ``simulate(load_scenario("paper-square",
        duration=duration), solver=solver, estimator=estimator, seed=3)``.
    min_distance
        The run's closest approach (m): the minimum over every recorded sample and all
        six vehicle pairs of the distance between recorded positions, computed by
        :func:`pairwise_distances` and rounded to 4 decimals; asserted on any machine
        for a portable entry, and on the one whose recording matches for the others.
    portable
        Whether the run leaves the last bits of rounding where they are (a gradient
        solver converging to its tolerance) rather than amplifying them (a swarm's
        ranking, a repair that feeds a heading's last bit into an input).
    """

    solver: str
    estimator: str
    duration: float
    min_distance: float
    corner: bool = False

    @property
    def portable(self) -> bool:
        """ipopt's runs do not amplify rounding; the swarms' do."""
        return self.solver == "ipopt"

    @property
    def key(self) -> str:
        """The prefix of the entry's arrays in the file."""
        return f"{self.solver}_{self.estimator}" + ("_corner" if self.corner else "")


ENTRIES = [
    # pso never comes closer than the initial spacing: vehicles 1-2 (and 1-3, 2-4) at t = 0
    Entry("pso", "truth", 20.0, min_distance=4.0),
    # the others close in on it by a few mm to 1 cm, vehicles 2-4 within the first second
    Entry("rhpso", "truth", 20.0, min_distance=3.9897),  # at t = 0.6 s
    Entry("smc-pso", "truth", 20.0, min_distance=3.9973),  # at t = 0.2 s
    Entry("smc-pso", "kalman", 20.0, min_distance=3.9946),  # at t = 0.4 s
    Entry("ipopt", "truth", 8.0, min_distance=3.9940),  # at t = 0.4 s
    # 50 s, past the first corner (recorded before the move into subpackages); the
    # closest approaches are in the corner's turn, as measured; rhpso's depends on the
    # machine (3.3034 on the Intel recording, 3.8437 on the AMD one: the run diverges)
    Entry("pso", "truth", 50.0, min_distance=3.1246, corner=True),
    Entry("rhpso", "truth", 50.0, min_distance=3.8437, corner=True),
    Entry("smc-pso", "truth", 50.0, min_distance=3.7918, corner=True),
    Entry("ipopt", "truth", 50.0, min_distance=3.7811, corner=True),
]


CORNER_ENTRIES = [e for e in ENTRIES if e.corner]
PORTABLE_ENTRIES = [e for e in ENTRIES if e.portable]


@dataclass(frozen=True)
class Recording:
    """One golden file: its name, every array by key and its meta (parsed)."""

    name: str
    arrays: dict[str, FloatArray]
    meta: dict[str, Any]

    @classmethod
    def load(cls, path: Path) -> Recording:
        with np.load(path) as golden:
            arrays = {key: golden[key] for key in golden.files if key != "meta"}
            meta = json.loads(str(golden["meta"]))
        return cls(path.name, arrays, meta)

    def differences(self) -> list[str]:
        """The signature fields where this machine differs from the recording's."""
        return signature_differences(self.meta["signature"], float_signature())


@pytest.fixture(scope="module")
def recordings() -> list[Recording]:
    """Every golden file."""
    return [Recording.load(path) for path in RECORDINGS]


@pytest.fixture(scope="module")
def matching(recordings: list[Recording]) -> Recording | None:
    """The recording made on a machine of this machine's signature, if there is one."""
    same = [r for r in recordings if not r.differences()]
    assert len(same) <= 1, [r.name for r in same]
    return same[0] if same else None


@pytest.fixture(scope="module")
def recorded(recordings: list[Recording], matching: Recording | None) -> Recording:
    """This machine's recording, else the first one (for what holds on any machine)."""
    return matching or recordings[0]


@pytest.fixture(scope="module", params=ENTRIES, ids=[e.key for e in ENTRIES])
def entry(request: pytest.FixtureRequest) -> Entry:
    return cast(Entry, request.param)


@pytest.fixture(scope="module")
def run(entry: Entry, recorded: Recording) -> SimulationResult:
    """The entry's run made again (skipped where its recorded compiled C cannot be)."""
    meta = recorded.meta
    if meta["compiled"] and entry.solver in meta["compiled_solvers"] and find_compiler() is None:
        pytest.skip(
            f"{entry.key} was recorded with compiled C and no C compiler is found here "
            "($CC, cc, gcc): interpreted CasADi differs in the last bits"
        )
    scenario = load_scenario("paper-square", duration=entry.duration)
    return simulate(scenario, solver=entry.solver, estimator=entry.estimator, seed=3)


def major_minor(version: str) -> tuple[str, ...]:
    return tuple(version.split(".")[:2])


def version_note(meta: dict[str, Any]) -> str:
    """Why an equality may fail: the installed casadi or numpy major.minor is not the
    recorded one (empty when both are)."""
    installed = {"casadi": str(casadi.CasadiMeta.version()), "numpy": np.__version__}
    differ = [
        f"{name} {meta[name]} recorded, {version} installed"
        for name, version in installed.items()
        if major_minor(version) != major_minor(meta[name])
    ]
    if not differ:
        return ""
    return f" ({'; '.join(differ)}: results may differ in the last bits between versions)"


def pairwise_distances(states: FloatArray) -> FloatArray:
    """Distances of every vehicle pair i < j at every sample, shape (K+1, n_pairs)."""
    positions = states[:, :, :2]
    i, j = np.triu_indices(states.shape[1], k=1)
    return np.asarray(np.linalg.norm(positions[:, i] - positions[:, j], axis=-1), dtype=float)


def reference_pose(time: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The square's reference on its first two legs: positions (K+1, 2) and headings
    ψ_r (K+1,): +x from (0, 0), then +y from (20, 0) from the first corner on."""
    assert time[-1] < SECOND_CORNER
    first = time < FIRST_CORNER
    along = REFERENCE_SPEED * time
    x = np.where(first, along, REFERENCE_SPEED * FIRST_CORNER)
    y = np.where(first, 0.0, along - REFERENCE_SPEED * FIRST_CORNER)
    return np.stack([x, y], axis=1), np.where(first, 0.0, np.pi / 2)


def formation_errors(states: FloatArray, time: FloatArray) -> FloatArray:
    """e(t) of Eq. 29 for P1 on the reference's first two legs (t < 80 s), from the
    states.

    Desired positions (Eq. 2, offsets p^o in the path frame, rotated by R(ψ_r)):
    η_jd = (Σ_{i∈N_j}(p_i + R(ψ_r)(p_j^o − p_i^o)) + μ_j(p_r + R(ψ_r)p_j^o)) / (|N_j| +
    μ_j) with the actual positions p_i and the reference p_r; errors in the body frame
    (Eq. 3), e = √(mean_j 0.2(x_e² + y_e²)).
    """
    positions = states[:, :, :2]
    reference, psi_r = reference_pose(time)
    c, s = np.cos(psi_r)[:, None], np.sin(psi_r)[:, None]

    def rotated(offset: FloatArray) -> FloatArray:
        return np.hstack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])

    squared = np.zeros(time.shape)
    for j, (neighbors, mu) in enumerate(zip(NEIGHBORS, MU, strict=True)):
        total = mu * (reference + rotated(P1[j]))
        for i in neighbors:
            total = total + positions[:, i] + rotated(P1[j] - P1[i])
        desired = total / (len(neighbors) + mu)
        dx, dy = (desired - positions[:, j]).T
        psi = states[:, j, 2]
        x_e = np.cos(psi) * dx + np.sin(psi) * dy  # R(ψ_j)ᵀ (η_jd − η_j), positions
        y_e = -np.sin(psi) * dx + np.cos(psi) * dy
        squared += 0.2 * (x_e**2 + y_e**2)
    return np.asarray(np.sqrt(squared / N_VEHICLES), dtype=float)


def sample_times(entry: Entry) -> FloatArray:
    return np.asarray(DT * np.arange(round(entry.duration / DT) + 1), dtype=float)


def test_every_recording_holds_the_entries_and_their_provenance(
    recordings: list[Recording],
) -> None:
    assert len(recordings) >= 2  # the Intel AVX-512 and the AMD AVX2 machines at least
    keys = {f"{e.key}_{field}" for e in ENTRIES for field in FIELDS}
    for recording in recordings:
        assert set(recording.arrays) == keys, recording.name
        for e in ENTRIES:
            steps = round(e.duration / DT)
            assert recording.arrays[f"{e.key}_states"].shape == (steps + 1, N_VEHICLES, 3)
            assert recording.arrays[f"{e.key}_inputs"].shape == (steps, N_VEHICLES, 2)
            assert recording.arrays[f"{e.key}_current"].shape == (steps + 1, N_VEHICLES, 2)
        meta = recording.meta
        assert meta["casadi"] == "3.8.2" and major_minor(meta["numpy"]) == ("2", "4")
        assert meta["compiled"] is True
        assert meta["compiled_solvers"] == ["pso", "rhpso", "smc-pso"]
        signature = meta["signature"]
        assert recording.name.startswith(f"{signature['machine']}-"), recording.name
        assert {"numpy_dispatch", "cpu", "libc", "blas", "compiler"} <= set(signature)


def test_runs_are_this_machines_recording_bit_for_bit(
    entry: Entry, run: SimulationResult, matching: Recording | None, recordings: list[Recording]
) -> None:
    if matching is None:
        nearest = min(recordings, key=lambda r: len(r.differences()))
        pytest.skip(
            f"no golden recording for this machine's float signature (nearest "
            f"{nearest.name}: {'; '.join(nearest.differences()[:4])}): bit-for-bit does not "
            "apply here; record one with python tests/data/make_golden.py --why ..."
        )
    note = version_note(matching.meta)
    for field, attribute in FIELDS.items():
        got, want = getattr(run, attribute), matching.arrays[f"{entry.key}_{field}"]
        assert got.shape == want.shape, f"{entry.key} {field}: shape {got.shape}{note}"
        differ = got != want
        assert not differ.any(), (
            f"{entry.key} {field}: {int(differ.sum())} of {differ.size} values differ, "
            f"largest by {np.abs(got - want).max():.3g}{note}"
        )


@pytest.mark.parametrize(
    "entry", PORTABLE_ENTRIES, ids=[e.key for e in PORTABLE_ENTRIES], scope="module"
)
def test_portable_runs_agree_with_every_machines_recording(
    entry: Entry, run: SimulationResult, recordings: list[Recording]
) -> None:
    """ipopt's runs, on this machine, against the recordings of every machine."""
    for recording in recordings:
        for field, attribute in FIELDS.items():
            got, want = getattr(run, attribute), recording.arrays[f"{entry.key}_{field}"]
            np.testing.assert_allclose(
                got,
                want,
                rtol=0,
                atol=PORTABLE_ATOL,
                err_msg=f"{entry.key} {field} {recording.name}",
            )


def test_every_solve_was_ok_and_no_step_fell_back(run: SimulationResult) -> None:
    assert not run.fallbacks.any()
    assert all(SolveStatus(status).ok for status in run.statuses.ravel())
    assert set(run.statuses.ravel()) == {"success"}  # as measured: never merely acceptable


def test_the_runs_eq29_errors_are_the_independent_ones(entry: Entry, run: SimulationResult) -> None:
    time = sample_times(entry)
    assert np.allclose(run.time, time, rtol=0, atol=1e-9)
    expected = formation_errors(run.states, time)
    np.testing.assert_allclose(run.errors, expected, rtol=0, atol=1e-12)


def test_no_pair_comes_within_two_radii(
    entry: Entry, run: SimulationResult, matching: Recording | None
) -> None:
    assert 2 * load_scenario("paper-square").vehicles.radius == TWO_RHO
    distances = pairwise_distances(run.states)
    assert distances.min() >= TWO_RHO
    if entry.portable or matching is not None:
        assert distances.min() == pytest.approx(entry.min_distance, abs=1e-4)


def test_every_recording_keeps_two_radii(recordings: list[Recording]) -> None:
    for recording in recordings:
        for e in ENTRIES:
            assert pairwise_distances(recording.arrays[f"{e.key}_states"]).min() >= TWO_RHO


def test_the_formation_error_settles_after_the_initial_transient(
    entry: Entry, run: SimulationResult
) -> None:
    time = sample_times(entry)
    errors = formation_errors(run.states, time)
    assert errors[0] == pytest.approx(E_INITIAL, abs=1e-4)
    settled = (time >= SETTLED_FROM - 1e-9) & (time <= SETTLED_UNTIL + 1e-9)
    assert errors[settled].max() < E_SETTLED


@pytest.mark.parametrize(
    "entry", CORNER_ENTRIES, ids=[e.key for e in CORNER_ENTRIES], scope="module"
)
def test_the_formation_error_recovers_after_the_first_corner(
    entry: Entry, run: SimulationResult
) -> None:
    time = sample_times(entry)
    errors = formation_errors(run.states, time)
    at_corner = np.flatnonzero(np.isclose(time, FIRST_CORNER))[0]
    assert errors[at_corner] > E_CORNER > errors[at_corner - 1]
    assert errors[time >= RECOVERED_FROM - 1e-9].max() < E_SETTLED


def test_inputs_and_true_current_stay_in_their_bounds(run: SimulationResult) -> None:
    inputs = run.inputs
    assert inputs[..., 0].min() >= 0.0 and inputs[..., 0].max() <= U_MAX
    assert np.abs(inputs[..., 1]).max() <= OMEGA_MAX
    current = run.current_true
    speed = np.hypot(current[..., 0], current[..., 1])
    direction = np.degrees(np.arctan2(current[..., 1], current[..., 0]))
    tol = 1e-12
    assert SPEED_BAND[0] - tol <= speed.min() and speed.max() <= SPEED_BAND[1] + tol
    assert DIRECTION_BAND_DEG[0] - tol <= direction.min()
    assert direction.max() <= DIRECTION_BAND_DEG[1] + tol


def test_the_true_current_is_the_seeds_not_the_controllers(recordings: list[Recording]) -> None:
    """The current process draws from its own stream: the same in every entry of seed 3
    (each shorter run's is the start of the longest's), on every machine (it is drawn
    and clipped with exact arithmetic only)."""
    longest = max(ENTRIES, key=lambda e: e.duration)
    first = recordings[0].arrays[f"{longest.key}_current"]
    for recording in recordings:
        for e in ENTRIES:
            current = recording.arrays[f"{e.key}_current"]
            assert np.array_equal(current, first[: len(current)]), (recording.name, e.key)
