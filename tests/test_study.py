"""Studies: grids from TOML, seeds keyed by cell and run, serial = pool = dask, resume,
failures, truncated files, bootstrap intervals, bad study files, the folder's study.json,
quick mode in the outputs, the paper report's p95 sentence."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox.errors import ScenarioError, StudyInterrupted
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.study import (
    TIMING_KEYS,
    RunOutcome,
    RunTask,
    definition_hash,
    execute,
    plan,
    run_seed,
    run_study,
)
from rhc_toolbox.experiments.study_report import cell_row, run_interval
from rhc_toolbox.experiments.studyfile import bundled_studies, read_study, study_from_dict
from tests.helpers import assert_one_line_error, run_cli

TINY: dict[str, Any] = {
    "name": "tiny",
    "base": "paper-square",
    "runs": 2,
    "seed": 7,
    "set": {
        "duration": 1.0,
        "solver.particles": 6,
        "solver.generations": 3,
        "solver.candidates": 12,
    },
    "axis": [
        {"path": "solver.name", "values": ["pso", "smc-pso"]},
        {"path": "current.speed", "values": [0.2, 0.4]},
    ],
}


def without_timing(root: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for path in sorted((root / "runs").glob("*/*.json")):
        summary = json.loads(path.read_text())
        out[f"{path.parent.name}/{path.name}"] = {
            k: v for k, v in summary.items() if k not in TIMING_KEYS
        }
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("serial")
    run_study(study_from_dict(TINY), root, workers=1, progress=False)
    return root


def test_grid_cells_and_seeds_keyed_by_cell_and_run(serial: Path) -> None:
    spec = study_from_dict(TINY)
    cells = spec.cells()
    assert len(cells) == 4 and len({c.key for c in cells}) == 4
    assert [dict(c.label) for c in cells][1] == {"solver.name": "pso", "current.speed": 0.4}
    summaries = without_timing(serial)
    assert len(summaries) == 8
    for name, s in summaries.items():
        cell, index = name.split("/")
        assert s["seed"] == run_seed(7, cell, int(index[: -len(".json")]))
    assert len({s["seed"] for s in summaries.values()}) == 8
    table = (serial / "table.md").read_text()
    assert table.count("| complete |") == 4


def test_serial_pool_and_dask_give_identical_results(serial: Path, tmp_path: Path) -> None:
    pool = tmp_path / "pool"
    run_study(study_from_dict(TINY), pool, workers=2, progress=False)
    assert without_timing(pool) == without_timing(serial)
    assert (pool / "table.csv").read_bytes() == (serial / "table.csv").read_bytes()
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = tmp_path / "dask"
        run_study(study_from_dict(TINY), dask, scheduler=cluster.scheduler_address, progress=False)
    assert without_timing(dask) == without_timing(serial)
    assert (dask / "table.csv").read_bytes() == (serial / "table.csv").read_bytes()


class Interrupt:
    """A runner that raises KeyboardInterrupt after ``after`` runs (picklable)."""

    def __init__(self, after: int) -> None:
        self.after, self.calls = after, 0

    def __call__(self, task: RunTask) -> RunOutcome:
        if self.calls >= self.after:
            raise KeyboardInterrupt
        self.calls += 1
        return execute(task)


class Counting:
    def __init__(self) -> None:
        self.tasks: list[RunTask] = []

    def __call__(self, task: RunTask) -> RunOutcome:
        self.tasks.append(task)
        return execute(task)


def test_resume_after_an_interrupt_recomputes_nothing_finished(
    serial: Path, tmp_path: Path
) -> None:
    root = tmp_path / "study"
    with pytest.raises(StudyInterrupted) as interrupted:  # a KeyboardInterrupt
        run_study(study_from_dict(TINY), root, workers=1, progress=False, runner=Interrupt(3))
    assert isinstance(interrupted.value, KeyboardInterrupt) and interrupted.value.kept == 3
    assert str(interrupted.value) == f"3 runs kept in {root}; continue with --resume"
    done = without_timing(root)
    assert len(done) == 3  # only complete runs are left
    assert not [p for p in (root / "runs").rglob(".*")]  # no temporary files
    with pytest.raises(ScenarioError, match="--resume"):
        run_study(study_from_dict(TINY), root, workers=1, progress=False)
    counting = Counting()
    result = run_study(
        study_from_dict(TINY), root, workers=1, resume=True, progress=False, runner=counting
    )
    assert len(counting.tasks) == 5 and result.computed == 5
    assert not {f"{t.cell}/{t.index}.json" for t in counting.tasks} & set(done)
    assert without_timing(root) == without_timing(serial)
    again = Counting()
    run_study(study_from_dict(TINY), root, workers=1, resume=True, progress=False, runner=again)
    assert again.tasks == []


def failing(task: RunTask) -> RunOutcome:
    """Fails run 1 of every smc-pso cell (picklable for the pool)."""
    if task.index == 1 and task.scenario["solver"]["name"] == "smc-pso":
        try:
            raise RuntimeError("injected failure")
        except RuntimeError:
            import traceback

            return RunOutcome(task, error=traceback.format_exc())
    return execute(task)


def test_a_failing_run_is_recorded_and_the_others_carry_on(tmp_path: Path) -> None:
    result = run_study(study_from_dict(TINY), tmp_path, workers=2, progress=False, runner=failing)
    assert result.failed == 2 and result.computed == 8
    assert sorted(len(c.summaries) for c in result.cells) == [1, 1, 2, 2]
    failures = list((tmp_path / "failed").glob("*.txt"))
    assert len(failures) == 2 and "injected failure" in failures[0].read_text()
    table = (tmp_path / "table.md").read_text()
    assert table.count("incomplete (1/2, 1 failed)") == 2 and table.count("| complete |") == 2
    # resuming retries exactly the failed runs
    counting = Counting()
    run_study(
        study_from_dict(TINY), tmp_path, workers=1, resume=True, progress=False, runner=counting
    )
    assert sorted(t.index for t in counting.tasks) == [1, 1]
    assert not list((tmp_path / "failed").glob("*.txt"))


def test_a_truncated_file_is_not_counted_as_done(serial: Path, tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(serial, root)
    summary = sorted((root / "runs").glob("*/0.json"))[0]
    summary.write_text(summary.read_text()[:40])  # cut mid-file
    traces = sorted((root / "runs").glob("*/1.npz"))[0]
    traces.write_bytes(traces.read_bytes()[:100])
    counting = Counting()
    run_study(study_from_dict(TINY), root, workers=1, resume=True, progress=False, runner=counting)
    assert len(counting.tasks) == 2
    assert without_timing(root) == without_timing(serial)


def test_a_cells_p_ca_interval_is_the_mean_collisions_interval_turned_over() -> None:
    """p_ca = 100 (1 − mean collisions per run / windows): its interval is the mean's
    (bootstrap over runs) mapped through that line, so the high end of the collisions
    gives the low end of p_ca; a single run has no interval."""
    rng = np.random.default_rng(0)
    per_run = rng.integers(0, 3, 40).astype(float)  # 0–2 of 3 windows per run
    low, high = run_interval(per_run)
    assert low < per_run.mean() < high
    summaries = [
        {"collisions_per_window": [int(k > 0), int(k > 1), 0], "steady_error": 0.05 + 0.001 * i}
        | {"mean_error": 0.1, "min_distance": 1.0, "collision_events": [], "seed": i}
        for i, k in enumerate(per_run)
    ]
    cell = CellRuns(
        study_from_dict(TINY).cells(False)[0], 40, tuple(summaries), tuple(range(40)), ()
    )
    row = cell_row(cell)
    assert row["p_ca"] == pytest.approx(100 * (1 - per_run.sum() / 120))
    assert row["p_ca_low"] == pytest.approx(100 * (1 - high / 3))
    assert row["p_ca_high"] == pytest.approx(100 * (1 - low / 3))
    assert row["steady_low"] < row["steady_error"] < row["steady_high"]
    assert all(math.isnan(v) for v in run_interval([1.0]))


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"typo": 1}, "typo"),
        ({"axis": [{"path": "solver.name", "values": []}]}, r"axis\[0\]\.values"),
        ({"axis": [{"path": "solver.generationz", "values": [1]}]}, "solver.generationz"),
        (
            {"axis": [{"paths": ["solver.name", "current.speed"], "values": [["pso"]]}]},
            r"values\[0\]",
        ),
        ({"axis": [{"path": "current.speed", "values": [-1.0]}]}, "current.speed"),
        ({"runs": 0}, "runs"),
        ({"report": "pie"}, "report"),
    ],
)
def test_bad_study_files(change: dict[str, Any], field: str) -> None:
    with pytest.raises(ScenarioError, match=field):
        study_from_dict({**TINY, **change})


def test_bad_study_file_on_the_command_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\n[[axis]]\npath = "solver.particlez"\nvalues = [3]\n')
    out = tmp_path / "out"
    line = assert_one_line_error(run_cli("study", str(path), "--out", str(out)))
    assert "solver.particlez" in line
    assert not out.exists()


def test_bundled_studies_validate_and_the_paper_study_runs_quick(tmp_path: Path) -> None:
    names = bundled_studies()
    assert {"table1", "fig8", "ablation", "fig9", "paper", "estimators"} <= set(names)
    for name in names:
        read_study(name)
    result = run_study("paper", tmp_path, quick=True, progress=False)
    assert result.failed == 0 and all(c.complete for c in result.cells)
    report = (tmp_path / "report.md").read_text()
    for heading in ("Table 1", "Fig. 8", "Ablation", "Fig. 9", "Figs. 6, 7 and 10"):
        assert heading in report
    # every claim is a tested line with its verdict (issue 33)
    for claim in (
        "*At 0.4 m/s the paper's claim p_ca(proposed) > p_ca(RHPSO)* — **",
        "*The proposed method shows the minimum error* — **",
        "*More generations lower the conventional PSO's error* — **",
        "*warm start on lowers N_co* — **",
        "*repair on lowers the steady error* — **",
    ):
        assert claim in report, claim
    assert "Our cells against the paper's published counts" in report
    assert "refuted" not in report and "Measured ordering" not in report
    # quick mode says so: title, a line under it, every section; each study's table too
    assert report.startswith("# paper (quick): a smoke test of the report, not the paper's")
    assert "\n**Quick mode** (`--quick`): every included study ran its `[quick]`" in report
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    assert len(headings) == 5 and all(h.endswith(" (quick)") for h in headings)
    for name in ("table1", "fig8", "ablation", "fig9"):
        assert (tmp_path / name / "table.md").read_text().startswith(f"# {name} (quick)\n")
    # the p95 sentence follows what was measured (20 timing cells)
    with (tmp_path / "fig9" / "timing.csv").open() as handle:
        p95 = [float(row["solve_p95_ms"]) for row in csv.DictReader(handle)]
    expected = "Every p95 is below δt = 200 ms" if max(p95) < 200 else "cells is not below δt"
    assert len(p95) == 20 and expected in report
    figures = ("fig8/fig8.png", "fig9/fig9.png", "fig6_smc_pso.png", "fig10_pso_tracking.png")
    for figure in (*figures, "fig10_pso.png"):
        assert (tmp_path / figure).stat().st_size > 1000
    assert "re-simulated bit for bit" in report
    # table1 and fig8 share the smc-pso cell at 0.4 m/s: computed once, labelled by each
    fig8 = (tmp_path / "fig8" / "table.md").read_text()
    assert "solver.generations" in next(line for line in fig8.splitlines() if line[:1] == "|")
    assert fig8.count("| smc-pso | shared | 50 |") == 1
    # the conventional PSO (tracking objective) has its own column in Table 1
    assert "| conventional PSO (pso, tracking) (ours) | pso (shared) (ours) |" in report
    assert "current.speed" in (tmp_path / "table1" / "table.md").read_text()


def test_scaling_study_quick_reports_every_swarm_size(tmp_path: Path) -> None:
    """The bundled scaling study (swarm16-gyre at N = 4, 8, 16) in quick mode: one row
    per N in scaling.md and timing.csv, per-step loop times measured, and the figure."""
    result = run_study("scaling", tmp_path / "s", quick=True, workers=1, progress=False)
    assert all(c.complete for c in result.cells)
    text = (tmp_path / "s" / "scaling.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [r.split("|")[1].strip() for r in rows] == ["4", "8", "16"]
    assert rows[0].split("|")[4].strip() == "1.00"  # growth vs the smallest N
    timing = (tmp_path / "s" / "timing.csv").read_text().splitlines()
    head = timing[0].split(",")
    for line in timing[1:]:
        values = dict(zip(head, line.split(","), strict=True))
        assert float(values["step_wall_ms"]) > 0 and values["vehicles"] in ("4", "8", "16")
    assert (tmp_path / "s" / "scaling.png").stat().st_size > 10_000


def test_definition_hash_is_the_cells_and_seed_not_the_run_count() -> None:
    spec = study_from_dict(TINY)

    def definition(quick_mode: bool = False, **change: Any) -> str:
        study = study_from_dict({**TINY, **change})
        return definition_hash({study.name: plan(study, quick_mode)}, {study.name: study.seed})

    same = definition()
    assert (
        definition(runs=5)
        == same
        == definition_hash({spec.name: plan(spec, False)}, {spec.name: spec.seed})
    )
    assert definition(seed=8) != same
    assert definition(axis=TINY["axis"][:1]) != same
    assert definition(quick_mode=True) == same  # no [quick] set: the same cells, fewer runs
    shorter = {"set": {"duration": 0.6}}
    assert definition(quick_mode=True, quick=shorter) != same  # other scenarios
    assert len(same) == 16


def test_the_folder_records_its_study_and_refuses_another_before_writing(
    serial: Path, tmp_path: Path
) -> None:
    marker = json.loads((serial / "study.json").read_text())
    assert marker["name"] == "tiny" and marker["quick"] is False
    assert marker["cells"] == [c.key for c in study_from_dict(TINY).cells()]
    assert marker["runs_per_cell"] == {"tiny": 2}
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(serial, root)
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    other = study_from_dict({**TINY, "name": "other"})
    with pytest.raises(ScenarioError, match=r"holds study 'tiny'.*not 'other'"):
        run_study(other, root, resume=True, progress=False)
    with pytest.raises(ScenarioError, match="it ran without --quick"):  # shorter quick cells
        run_study(
            study_from_dict({**TINY, "quick": {"set": {"duration": 0.6}}}),
            root,
            resume=True,
            quick=True,
            progress=False,
        )
    assert {p: p.read_bytes() for p in root.rglob("*") if p.is_file()} == before


def test_an_unreachable_scheduler_is_a_scenario_error_and_writes_nothing(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    with pytest.raises(
        ScenarioError, match=r"cannot reach a dask scheduler at tcp://127\.0\.0\.1:1"
    ):
        run_study(
            study_from_dict(TINY),
            tmp_path / "out",
            scheduler="tcp://127.0.0.1:1",
            connect_timeout=0.5,
            progress=False,
        )
    assert not (tmp_path / "out").exists()


def test_p95_sentence_says_below_dt_only_when_every_p95_is() -> None:
    from rhc_toolbox.experiments.paper_report import p95_sentence

    def row(cell: str, solver: str, horizon: int, p95: float) -> dict[str, Any]:
        return {"cell": cell, "solver": solver, "horizon": horizon, "solve_p95_ms": p95}

    dt = {"a": 200.0, "b": 200.0, "c": 200.0}
    below = [row("a", "pso", 10, 12.5), row("b", "ipopt", 30, 199.0), row("c", "pso", 30, math.nan)]
    assert p95_sentence(below, dt) == (
        "Every p95 is below δt = 200 ms (largest 199.00 ms, ipopt at M = 30), as the paper says."
    )
    over = [row("a", "pso", 10, 12.5), row("b", "ipopt", 30, 250.0), row("c", "smc-pso", 30, 201.5)]
    assert p95_sentence(over, dt) == (
        "The p95 of 2 of 3 cells is not below δt = 200 ms, unlike what the paper says: "
        "ipopt at M = 30 by 50.00 ms (250.00 ms); smc-pso at M = 30 by 1.50 ms (201.50 ms)."
    )
    mixed = p95_sentence([row("a", "pso", 10, 150.0)], {"a": 100.0})
    assert mixed is not None and mixed.startswith("The p95 of 1 of 1 cells is not below δt = 100")
    assert p95_sentence([row("c", "pso", 30, math.nan)], dt) is None
    assert p95_sentence([], dt) is None


def test_quick_figures_say_quick(serial: Path, tmp_path: Path) -> None:
    from rhc_toolbox.experiments.study_report import error_band_figure
    from rhc_toolbox.plots.style import mark_titles, new_figure

    quick = run_study(study_from_dict(TINY), tmp_path / "q", quick=True, workers=1, progress=False)
    assert error_band_figure(quick, quick.cells).axes[0].get_title() == (
        "tiny: mean formation error over runs (quick)"
    )
    full = run_study(study_from_dict(TINY), serial, resume=True, workers=1, progress=False)
    assert error_band_figure(full, full.cells).axes[0].get_title().endswith("over runs")
    fig = new_figure()
    fig.add_subplot().set_title("distances")
    fig.add_subplot()
    assert [ax.get_title() for ax in mark_titles(fig, " (quick)").axes] == [
        "distances (quick)",
        "(quick)",
    ]


def test_the_published_cells_keep_their_keys_and_so_their_seeds() -> None:
    """``solver.objective`` came after Table 1 was measured: at its key-neutral value
    ("shared") it is left out of the cell key, so the published cells keep their keys
    (and run seeds, :func:`run_seed`); the tracking objective is a cell of its own."""
    cells = {
        (c.label["solver.name"], c.label["solver.objective"], c.label["current.speed"]): c.key
        for c in read_study("table1").cells()
    }
    assert cells[("smc-pso", "shared", 0.4)] == "9de865594b25a7a0"  # the key measured before
    assert cells[("rhpso", "shared", 0.2)] == "ad846982fae54e8e"
    assert cells[("pso", "tracking", 0.4)] != cells[("pso", "shared", 0.4)]
    assert len(set(cells.values())) == len(cells)


def _table1_row(name: str, objective: str, speed: float, n_co: int) -> dict[str, Any]:
    return {
        "solver.name": name,
        "solver.objective": objective,
        "current.speed": speed,
        "N_co": n_co,
        "N_total": 90,
        "p_ca": 100 * (1 - n_co / 90),
        "p_ca_low": math.nan,
        "p_ca_high": math.nan,
    }


def test_table_1s_claim_is_judged_by_fishers_test_holm_adjusted_over_the_speeds() -> None:
    """smc-pso against rhpso: 0 vs 30 of 90 windows at 0.2 m/s (fewer: the paper's claim
    reproduced), 6 vs 6 at 0.3 (not shown, never "refuted"), 19 vs 1 at 0.4 (more:
    contradicted). The smallest p is multiplied by 3 (Holm over the three speeds)."""
    from scipy.stats import fisher_exact

    from rhc_toolbox.experiments.paper_report import table1_section

    counts = {0.2: (0, 30), 0.3: (6, 6), 0.4: (19, 1)}
    rows = [
        _table1_row(name, "shared", speed, pair[i])
        for speed, pair in counts.items()
        for i, name in enumerate(("smc-pso", "rhpso"))
    ]
    lines = {line.split("*")[1]: line for line in table1_section(rows) if line.startswith("- *")}
    low = lines["At 0.2 m/s the paper's claim p_ca(proposed) > p_ca(RHPSO)"]
    same = lines["At 0.3 m/s the paper's claim p_ca(proposed) > p_ca(RHPSO)"]
    high = lines["At 0.4 m/s the paper's claim p_ca(proposed) > p_ca(RHPSO)"]
    assert "— **reproduced** here" in low and "— **contradicted** here" in high
    assert "— **not shown** here" in same
    assert "no difference detected with 90 corner windows per cell (6/90 vs 6/90" in same
    p_low = fisher_exact([[0, 90], [30, 60]]).pvalue
    assert f"p = {3 * p_low:.1e}" in low  # the smallest of three, × 3
    text = "\n".join(table1_section(rows))
    assert "rhpso at 0.4 m/s against the paper's RHPSO: differs (1/90 vs 30/90" in text
    assert "refuted" not in text


def test_a_steady_error_contrast_is_paired_only_on_the_same_seeds() -> None:
    """Cells on the same seeds are compared seed by seed (Wilcoxon): a constant shift of
    0.01 is then found with 8 pairs even though the spread between seeds (0.1) hides
    it from Mann–Whitney, which the cells on other seeds get."""
    from rhc_toolbox.experiments.paper_report import steady_contrast
    from rhc_toolbox.experiments.stats import MeanContrast, PairedContrast

    cell = study_from_dict(TINY).cells(False)[0]

    def runs(values: list[float], seeds: list[int]) -> CellRuns:
        summaries = tuple(
            {"seed": k, "steady_error": v} for k, v in zip(seeds, values, strict=True)
        )
        return CellRuns(cell, len(values), summaries, tuple(range(len(values))), ())

    base = [0.1 * i for i in range(8)]
    shifted = [v + 0.01 for v in base]
    paired = steady_contrast(runs(shifted, list(range(8))), runs(base, list(range(8))))
    assert isinstance(paired, PairedContrast) and paired.differs
    assert paired.mean_difference == pytest.approx(0.01)
    apart = steady_contrast(runs(shifted, list(range(8))), runs(base, list(range(8, 16))))
    assert isinstance(apart, MeanContrast) and not apart.differs
    assert steady_contrast(runs([0.1], [0]), runs(base, list(range(8)))) is None
