"""``contrasts.md`` of a paired study: every cell against the first, by McNemar's and
Wilcoxon's tests, Holm over the cells — on hand-made runs whose p-values are known."""

from __future__ import annotations

from pathlib import Path

from rhc_toolbox.experiments.contrasts import against_first, cell_label, contrast_lines, groups
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.study_report import axes_of
from rhc_toolbox.experiments.studyfile import read_study
from tests.helpers import hand_made_runs, run_cli

SEEDS = list(range(10))


def test_each_cell_is_judged_against_the_first_with_holm_over_the_cells() -> None:
    """Cell 2 collides on 8 seeds where the first does not: McNemar's exact p = 2·0.5⁸
    = 0.0078, × 2 by Holm = 0.016; its steady error is below the first's on all ten
    seeds: Wilcoxon's exact p = 2/2¹⁰ = 0.00195, × 2 = 0.0039. Cell 3 equals the first."""
    spec = read_study("safe-ablation")
    first, second, third = spec.cells(quick=True)[:3]
    base = [0.5 + 0.01 * k for k in SEEDS]
    cells = [
        hand_made_runs(first, [], base),
        hand_made_runs(second, list(range(8)), [v - 0.1 - 0.001 * k for k, v in enumerate(base)]),
        hand_made_runs(third, [], base),
    ]
    lines = against_first(cells, axes_of(spec))
    assert lines[0].startswith("Each cell against **solver.clearance_weight = 1.0")
    assert "Holm over the 2 cells" in lines[0]
    two, three = lines[2], lines[3]
    assert two.startswith("- **solver.clearance_first = False**: runs colliding differs")
    assert "McNemar's exact p = 0.016" in two and "Wilcoxon p = 0.0039" in two
    assert "no difference detected" in three and "Wilcoxon p = 1" in three
    assert cell_label(cells[2], axes_of(spec), cells[0]) == "solver.clearance_weight = 0.0"


def test_fewer_than_two_shared_seeds_or_cells_give_no_contrasts() -> None:
    spec = read_study("safe-ablation")
    first = spec.cells(quick=True)[0]
    one = CellRuns(first, 1, ({"seed": 0, "collision_events": [], "steady_error": 0.1},), (0,), ())
    assert against_first([one, one], axes_of(spec)) == []
    assert against_first([hand_made_runs(first, [], [0.1] * 10)], axes_of(spec)) == []


def test_a_paired_table_study_writes_its_contrasts(tmp_path: Path) -> None:
    out = tmp_path / "ablation"
    done = run_cli("study", "safe-ablation", "--quick", "--runs", "2", "--quiet", "--out", str(out))
    assert done.returncode == 0, done.stderr
    text = (out / "contrasts.md").read_text()
    assert text.startswith("# safe-ablation (quick): every cell against the first")
    assert text.count("\n- **") == 7  # the seven other cells


def test_with_two_axes_each_group_of_the_first_axis_has_its_own_reference() -> None:
    """The links study (backend × link setting): each backend's settings against its
    own perfect links, Holm within the backend."""
    spec = read_study("links")
    cells = [hand_made_runs(c, [], [0.1 + 0.01 * k for k in SEEDS]) for c in spec.cells(quick=True)]
    found = groups(cells, [a.paths for a in spec.axes])
    names = [{g.cell.scenario.solver.name for g in group} for group in found]
    assert all(len(n) == 1 for n in names) and len(found) == len(spec.axes[0].values)
    lines = contrast_lines(cells, [a.paths for a in spec.axes])
    heads = [line for line in lines if line.startswith("Each cell against")]
    assert len(heads) == len(found)


def test_a_paired_backends_study_writes_each_backend_against_the_first(tmp_path: Path) -> None:
    """The ``backends`` report also writes ``contrasts.md``: one line per backend after
    the first, both measures named with their tests."""
    study = tmp_path / "two.toml"
    study.write_text(
        'name = "two"\nbase = "paper-square"\nruns = 2\nseed = 5\nreport = "backends"\n'
        'paired = true\n\n[[axis]]\npath = "solver.name"\nvalues = ["pso", "rhpso", "cem"]\n\n'
        '[quick]\nruns = 2\nset = { duration = 2.0, "solver.particles" = 6, '
        '"solver.generations" = 3 }\n'
    )
    out = tmp_path / "two"
    done = run_cli("study", str(study), "--quick", "--quiet", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert (out / "backends.md").is_file()
    text = (out / "contrasts.md").read_text()
    assert "Each cell against **solver.name = pso**" in text
    lines = [line for line in text.splitlines() if line.startswith("- **")]
    assert [line.split("**")[1] for line in lines] == ["solver.name = rhpso", "solver.name = cem"]
    for line in lines:
        assert "McNemar's exact p = " in line and "Wilcoxon p = " in line, line


def test_holm_runs_over_every_tested_cell_of_the_study() -> None:
    """hull-matched (backend × plant): each backend's hull against its Eq. 1 is one
    test per measure, and "for every backend" is one family: a 10-seed sign-consistent
    rise gives Wilcoxon's exact p = 2/2¹⁰ = 0.00195 per backend, × 11 by Holm = 0.021."""
    spec = read_study("hull-matched")
    base = [0.1 + 0.01 * k for k in SEEDS]
    cells = [
        hand_made_runs(c, [], [v + (0.5 if k % 2 else 0.0) for v in base])
        for k, c in enumerate(spec.cells(quick=True))
    ]
    lines = contrast_lines(cells, [a.paths for a in spec.axes])
    heads = [line for line in lines if line.startswith("Each cell against")]
    assert len(heads) == len(spec.axes[0].values) == 11
    assert all(h.endswith("Holm over the 11 cells of the study for each.") for h in heads)
    tested = [line for line in lines if line.startswith("- **plant.model = dynamic**")]
    assert len(tested) == len(heads)
    assert all("Wilcoxon p = 0.021" in line for line in tested), tested[0]


def test_a_single_tested_cell_has_no_correction_to_make() -> None:
    spec = read_study("hull-matched")
    first, second = spec.cells(quick=True)[:2]
    base = [0.1 + 0.01 * k for k in SEEDS]
    cells = [hand_made_runs(first, [], base), hand_made_runs(second, [], [v + 0.5 for v in base])]
    lines = contrast_lines(cells, [a.paths for a in spec.axes])
    assert lines[0].endswith("one cell, so no correction.")
    assert "Wilcoxon p = 0.002" in lines[2]
