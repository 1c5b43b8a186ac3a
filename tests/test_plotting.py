"""The figure functions: colours and legends for many vehicles, Fig. 8/9 from plain
inputs and from runs, the admissible gain region with the scenario's point."""

from __future__ import annotations

import dataclasses

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.experiments.study_report import timing_figure, timing_series
from rhc_toolbox.plots import (
    admissible_gains,
    error_series,
    plot_distances,
    plot_error_bands,
    plot_gain_regions,
    plot_solve_times,
    plot_trajectories,
    solve_time_series,
)
from rhc_toolbox.plots.style import distinct_colors
from rhc_toolbox.sim.metrics import vehicle_pairs
from rhc_toolbox.sim.result import SimulationResult


@pytest.fixture(scope="module")
def run(short: Scenario) -> SimulationResult:
    return simulate(short, solver="pso", seed=0)


def _many(run: SimulationResult, n: int = 16) -> SimulationResult:
    """The run's states spread to ``n`` vehicles; pair (3, 9) is made the closest."""
    rng = np.random.default_rng(1)
    base = np.repeat(run.states[:, :1], n, axis=1)
    states = base + np.array([[[5.0 * j, 3.0 * (j % 4), 0.0] for j in range(n)]])
    states[:, 9, :2] = states[:, 3, :2] + 0.3 + 0.01 * rng.random((len(run.time), 2))
    pairs = vehicle_pairs(n)
    d = np.stack([np.linalg.norm(states[:, i, :2] - states[:, j, :2], axis=1) for i, j in pairs], 1)
    return dataclasses.replace(run, states=states, distances=d)


def _legend_texts(fig: Figure) -> list[str]:
    legends = [lg for ax in fig.axes if (lg := ax.get_legend()) is not None] + fig.legends
    return [t.get_text() for lg in legends for t in lg.get_texts()]


def test_distinct_colors_for_sixteen_and_beyond() -> None:
    for n in (4, 10, 16, 20, 33):
        colors = {mcolors.to_hex(c) for c in distinct_colors(n)}
        assert len(colors) == n


def test_trajectories_of_sixteen_vehicles_have_sixteen_colours(run: SimulationResult) -> None:
    fig = plot_trajectories(_many(run))
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("USV ")]
    assert len(lines) == 16
    assert len({mcolors.to_hex(ln.get_color()) for ln in lines}) == 16
    texts = _legend_texts(fig)
    assert len(texts) <= 16 + 1  # the vehicles and the reference
    assert "USV 16" in texts


def test_distance_legend_is_short_and_names_the_closest_pair(run: SimulationResult) -> None:
    many = _many(run)
    fig = plot_distances(many)
    texts = _legend_texts(fig)
    assert len(texts) <= 16
    assert len(texts) <= 9
    assert any(t.startswith("4–10 (min") for t in texts)  # 1-based names of (3, 9)
    assert "min over pairs" in texts
    (minimum,) = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "min over pairs"]
    assert np.allclose(
        minimum.get_ydata(), np.linalg.norm(many.states[:, 3, :2] - many.states[:, 9, :2], axis=1)
    )


def test_distances_of_four_vehicles_name_every_pair(run: SimulationResult) -> None:
    texts = _legend_texts(plot_distances(run))
    assert {"1–2", "1–3", "1–4", "2–3", "2–4", "3–4"} <= set(texts)
    assert {"collision 2ρ", "d_safe"} <= set(texts)


def test_error_bands_from_runs(short: Scenario) -> None:
    runs = [simulate(short, solver="pso", seed=s) for s in (0, 1, 2)]
    series = error_series(runs)
    assert list(series) == ["pso"]
    time, errors = series["pso"]
    assert np.array_equal(time, runs[0].time)
    assert errors.shape == (3, len(runs[0].time))
    fig = plot_error_bands(series, log=False)
    (line,) = fig.axes[0].get_lines()[:1]
    expected = (runs[0].errors + runs[1].errors + runs[2].errors) / 3
    assert np.allclose(line.get_ydata(), expected)
    assert line.get_label() == "pso (3 runs)"
    (band,) = [c for c in fig.axes[0].collections if isinstance(c, PolyCollection)]
    top = band.get_paths()[0].vertices[:, 1].max()
    assert top <= max(r.errors.max() for r in runs) + 1e-12


def test_error_bands_take_plain_arrays_and_check_shapes() -> None:
    t = np.linspace(0, 10, 11)
    fig = plot_error_bands({"a": (t, np.ones((4, 11))), "b": (t, 2 * np.ones(11))})
    assert [ln.get_label() for ln in fig.axes[0].get_lines()[:2]] == ["a (4 runs)", "b (1 run)"]
    with pytest.raises(ValueError, match="samples"):
        plot_error_bands({"a": (t, np.ones((2, 5)))})


def test_solve_times_from_runs_and_from_study_rows(short: Scenario) -> None:
    runs = [
        simulate(
            dataclasses.replace(short, controller=dataclasses.replace(short.controller, horizon=m)),
            solver="smc-pso",
            seed=0,
        )
        for m in (5, 8)
    ]
    series = solve_time_series(runs)
    assert sorted(series["smc-pso"]) == [5, 8]
    point = series["smc-pso"][5]
    assert point["total"] == pytest.approx(1e3 * np.median(runs[0].solve_times))
    assert "initialisation" in point
    fig = plot_solve_times(series)
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert "smc-pso" in labels and "smc-pso: initialisation" in labels
    rows = [
        {"solver": "pso", "horizon": 10, "solve_median_ms": 1.0},
        {"solver": "pso", "horizon": 20, "solve_median_ms": 2.0},
        {"solver": "smc-pso", "horizon": 10, "solve_median_ms": 2.0, "component_repair_ms": 0.5},
    ]
    assert timing_series(rows)["smc-pso"][10] == {"total": 2.0, "repair": 0.5}
    study_fig = timing_figure(rows)
    (pso,) = [ln for ln in study_fig.axes[0].get_lines() if ln.get_label() == "pso"]
    assert list(pso.get_xdata()) == [10, 20] and list(pso.get_ydata()) == [1.0, 2.0]


def _region(fig: Figure) -> tuple[Rectangle, Line2D]:
    ax = fig.axes[0]
    (rect,) = [p for p in ax.patches if p.get_gid() == "admissible"]
    (point,) = [ln for ln in ax.get_lines() if ln.get_gid() == "scenario"]
    assert isinstance(rect, Rectangle)
    return rect, point


def _inside(rect: Rectangle, point: Line2D) -> bool:
    (x,), (y,) = point.get_xdata(), point.get_ydata()
    x0, y0 = rect.get_xy()
    return bool(x0 <= x <= x0 + rect.get_width() and y0 <= y <= y0 + rect.get_height())


def test_gain_region_of_the_paper_contains_its_gains(paper: Scenario) -> None:
    rect, point = _region(plot_gain_regions(paper))
    # Eq. 21 with γ = 2, q_x = 0.2, r_u = 0.04: K_x ∈ [0.1002, 49.90]; K_ψ ∈ [0.0100, 0.5]
    # from Eq. 21 (q_ψ = 0.02, r_ω = 0.04) and Eq. 25 (ω_max/π = 0.5).
    x0, y0 = rect.get_xy()
    assert x0 == pytest.approx(0.10020, abs=1e-4)
    assert x0 + rect.get_width() == pytest.approx(49.8998, abs=1e-3)
    assert y0 == pytest.approx(0.0100, abs=1e-4)
    assert y0 + rect.get_height() == pytest.approx(0.5, abs=1e-9)
    assert _inside(rect, point)
    assert point.get_label().endswith("admissible")


@pytest.mark.parametrize(
    ("field", "value", "broken"),
    [("controller.K_psi", 0.6, "Eq. 25"), ("controller.K_x", 60.0, "Eq. 21 (x_e)")],
)
def test_gain_region_marks_a_violating_choice_outside(
    field: str, value: float, broken: str
) -> None:
    scenario = load_scenario("paper-square", **{field: value})
    rect, point = _region(plot_gain_regions(scenario))
    assert not _inside(rect, point)
    assert broken in point.get_label()
    region = admissible_gains(scenario)
    assert region.violated(*region.point) == [broken]


def test_figures_do_not_touch_pyplot(run: SimulationResult, paper: Scenario) -> None:
    plt.close("all")
    plot_trajectories(run, window=(0.0, 1.0))
    plot_distances(run)
    plot_gain_regions(paper)
    plot_error_bands(error_series([run]))
    assert plt.get_fignums() == []
