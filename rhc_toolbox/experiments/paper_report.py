"""``report.md`` of the ``paper`` study: our numbers beside the paper's, stated honestly.

This report **re-runs simulations**: one per method (see :func:`best_run_figures`).

Sections: Table 1 (N_co and p_ca per method and current speed, with bootstrap 95 %
intervals, beside the paper's), Fig. 8 (mean e(t) over runs; the ordering as measured),
the ablation of SMC-PSO's parts, Fig. 9 (solve time vs M; whether every p95 is below δt
as measured), and Figs. 6, 7 and 10 from
the best run (lowest steady error) of each method at 0.4 m/s — re-simulated from its
stored seed, which reproduces it bit for bit — and a list of which of the paper's
claims we reproduce and which we do not. A ``--quick`` study says so in the title, in a
line under it, in every section heading and in the figures' titles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.stats import (
    MeanContrast,
    PairedContrast,
    Rate,
    RateContrast,
    compare_means,
    compare_paired,
    compare_rates,
    holm_adjusted,
    verdict,
)
from rhc_toolbox.experiments.study_report import QUICK
from rhc_toolbox.experiments.tables import PAPER_TABLE1, format_value, interval
from rhc_toolbox.files import atomic_write
from rhc_toolbox.plots.runs import plot_distances, plot_trajectories
from rhc_toolbox.plots.style import mark_titles, save_png
from rhc_toolbox.sim.loop import simulate

METHODS: dict[str, tuple[str, str]] = {
    "conventional PSO (pso, tracking)": ("pso", "tracking"),
    "pso (shared)": ("pso", "shared"),
    "rhpso": ("rhpso", "shared"),
    "smc-pso": ("smc-pso", "shared"),
    "safe-pso (beyond the paper)": ("safe-pso", "shared"),
}
"""The methods of the paper's comparison by their report label: (``solver.name``,
``solver.objective``). The paper's conventional PSO does not take collisions into
account, so it is ``pso`` ranking by the tracking cost alone; ``pso`` on the shared cost
(collision penalty included) is a method of ours, named for what it is."""


def method_of(label: Mapping[str, Any]) -> str | None:
    """The :data:`METHODS` label of a cell or row (``solver.objective`` absent: the
    default, ``"shared"``), or None for a solver outside the comparison."""
    key = (label.get("solver.name"), label.get("solver.objective", "shared"))
    return next((name for name, method in METHODS.items() if method == key), None)


def _row(rows: list[dict[str, Any]], method: str, **match: Any) -> dict[str, Any] | None:
    for row in rows:
        if method_of(row) == method and all(row.get(k) == v for k, v in match.items()):
            return row
    return None


def _figure(label: str, out: Mapping[str, Any]) -> list[str]:
    """The section's figure, if it has one, linked relative to ``report.md`` (the figure
    lies in a subfolder of the study folder)."""
    if not out.get("figure"):
        return []
    path = Path(out["figure"])
    return [f"![{label}]({path.parent.name}/{path.name})", ""]


def _ci(row: dict[str, Any] | None) -> str:
    if row is None:
        return "–"
    return (
        f"{row['N_co']}/{row['N_total']}, {format_value(row['p_ca'], 1)} % "
        f"[{format_value(row['p_ca_low'], 1)}, {format_value(row['p_ca_high'], 1)}]"
    )


def table1_section(rows: list[dict[str, Any]]) -> list[str]:
    """Table 1 beside the paper's, and what it says: each claim judged by Fisher's exact
    test with the corner windows as trials (the paper's own unit), Holm-adjusted over
    the speeds, never by the counts alone."""
    lines = [
        "## Table 1: collisions at the corners (N_co / N_total, p_ca with 95 % CI)",
        "",
        "| V_c (m/s) | "
        + " | ".join(f"{m} (ours)" for m in METHODS)
        + " | RHPSO (paper) | proposed (paper) |",
        "|---|" + "---|" * (len(METHODS) + 2),
    ]
    ordering: list[tuple[float, RateContrast]] = []
    against_paper: list[tuple[str, RateContrast]] = []
    for speed, (r_n, r_p, p_n, p_p) in PAPER_TABLE1.items():
        ours = {m: _row(rows, m, **{"current.speed": speed}) for m in METHODS}
        lines.append(
            f"| {speed} | "
            + " | ".join(_ci(ours[m]) for m in METHODS)
            + f" | {r_n}/90, {r_p} % | {p_n}/90, {p_p} % |"
        )
        smc, rh = _corner_rate(ours["smc-pso"]), _corner_rate(ours["rhpso"])
        if smc and rh:
            ordering.append((speed, compare_rates(smc, rh)))
        for method, paper_n, paper in (("rhpso", r_n, "RHPSO"), ("smc-pso", p_n, "proposed")):
            if rate := _corner_rate(ours[method]):
                label = f"{method} at {speed} m/s against the paper's {paper}"
                against_paper.append((label, compare_rates(rate, Rate(paper_n, PAPER_WINDOWS))))
    lines += [
        "",
        "Columns: the paper's conventional PSO does not take collisions into account "
        '(`solver.objective = "tracking"`: it ranks particles by the tracking cost '
        "alone); `pso (shared)` ranks by the one cost, collision penalty included; "
        "every cell is judged by the shared cost and the same collision count.",
        "",
        "Tests: Fisher's exact test on N_co of N_total with the corner windows as trials "
        "(the paper's unit; the windows of one run are not independent, so the p-values "
        "lean small), Holm-adjusted over the contrasts of each list "
        "(`rhc_toolbox.experiments.stats`).",
        "",
    ]
    adjusted = holm_adjusted([c for _, c in ordering])
    for (speed, _), contrast in zip(ordering, adjusted, strict=True):
        lines.append(
            f"- *At {speed} m/s the paper's claim p_ca(proposed) > p_ca(RHPSO)* — "
            f"{verdict([contrast], expected=-1)} here: smc-pso against rhpso "
            f"{contrast.describe(WINDOW)}."
        )
    if against_paper:
        lines += ["", "Our cells against the paper's published counts (of 90 windows):", ""]
        judged = holm_adjusted([c for _, c in against_paper])
        for (label, _), contrast in zip(against_paper, judged, strict=True):
            lines.append(f"- {label}: {contrast.describe(WINDOW)}.")
    return lines


WINDOW = "corner window"
"""The trials of a Table 1 contrast."""
PAPER_WINDOWS = 90
"""N_total of every cell of the paper's Table 1 (three corners × 30 runs)."""


def _corner_rate(row: Mapping[str, Any] | None) -> Rate | None:
    """N_co of N_total of a Table 1 row (None without one, or without windows)."""
    if row is None or not row["N_total"]:
        return None
    return Rate(int(row["N_co"]), int(row["N_total"]))


def fig8_section(out: Mapping[str, Any]) -> list[str]:
    """Fig. 8: the steady error of every cell, and the paper's two claims about it
    judged by tests over runs (:func:`steady_contrast`), Holm-adjusted over each
    claim's contrasts."""
    rows = out["rows"]
    runs = {c.cell.key: c for c in out["cells"]}
    lines = ["## Fig. 8: mean e(t) over runs at 0.4 m/s", "", *_figure("fig8", out)]
    lines.append("| cell | runs | steady_error [95 % CI] | mean_error |")
    lines.append("|---|---|---|---|")
    for r in sorted(rows, key=lambda r: r["steady_error"]):
        lines.append(
            f"| {_fig8_label(r)} | {r['runs']} "
            f"| {interval(r['steady_error'], r['steady_low'], r['steady_high'])} "
            f"| {format_value(r['mean_error'])} |"
        )
    by_label = {_fig8_label(r): runs[r["cell"]] for r in rows if r["cell"] in runs}
    proposed = next((k for k in by_label if k.startswith("smc-pso")), None)
    paper_methods = [k for k in by_label if k.startswith(("rhpso", "conventional PSO"))]
    claims = []
    if proposed is not None and paper_methods:
        claims.append(
            (
                "The proposed method shows the minimum error",
                [(f"smc-pso against {k}", by_label[proposed], by_label[k]) for k in paper_methods],
            )
        )
    short = [k for k in paper_methods if k.startswith("conventional PSO") and "L=50" in k]
    long = [k for k in paper_methods if k.startswith("conventional PSO") and "L=100" in k]
    if short and long:
        claims.append(
            (
                "More generations lower the conventional PSO's error",
                [("L = 100 against L = 50", by_label[long[0]], by_label[short[0]])],
            )
        )
    if claims:
        lines += [
            "",
            "Tests: Mann–Whitney U on the runs' steady errors (Wilcoxon's signed-rank where "
            "two cells share their seeds), bootstrap 95 % interval of the difference of "
            "the means, Holm-adjusted over each claim's contrasts.",
            "",
        ]
    for claim, pairs in claims:
        contrasts = [steady_contrast(a, b) for _, a, b in pairs]
        if any(c is None for c in contrasts):
            lines.append(f"- *{claim}* — **not shown** (a cell has fewer than 2 runs).")
            continue
        judged = holm_adjusted([c for c in contrasts if c is not None])
        details = "; ".join(
            f"{label}: {c.describe()}" for (label, _, _), c in zip(pairs, judged, strict=True)
        )
        lines.append(f"- *{claim}* — {verdict(judged, expected=-1)}: {details}.")
    return lines


def _fig8_label(row: Mapping[str, Any]) -> str:
    """A Fig. 8 cell by its method and, for the conventional PSO, its generations."""
    name = method_of(row) or str(row.get("solver.name"))
    if name.startswith("conventional PSO"):
        name = "conventional PSO"
    generations = row.get("solver.generations")
    return name + (f" (L={generations})" if generations is not None else "")


def steady_contrast(a: CellRuns, b: CellRuns) -> PairedContrast | MeanContrast | None:
    """Two cells' steady errors: Wilcoxon's signed-rank test when they ran the same
    seeds (paired), Mann–Whitney U otherwise; None when a cell has fewer than 2 runs."""
    x = {s["seed"]: s["steady_error"] for s in a.summaries}
    y = {s["seed"]: s["steady_error"] for s in b.summaries}
    if len(x) < 2 or len(y) < 2:
        return None
    if x.keys() == y.keys():
        seeds = sorted(x)
        return compare_paired([x[k] for k in seeds], [y[k] for k in seeds])
    return compare_means(list(x.values()), list(y.values()))


ABLATION_FACTORS = {
    "SMC initialisation": "solver.smc_iterations",
    "repair": "solver.repair",
    "warm start": "solver.warm_start",
}
"""The ablation's factors by name: the label key (a true or non-zero value turns it on)."""
ABLATION_DEFAULTS = {"solver.smc_iterations": 1, "solver.repair": True, "solver.warm_start": False}


def _switches(label: Mapping[str, Any]) -> tuple[bool, ...]:
    """Which of :data:`ABLATION_FACTORS` a cell has on."""
    return tuple(bool(label.get(key, ABLATION_DEFAULTS[key])) for key in ABLATION_FACTORS.values())


def _off(key: tuple[bool, ...], i: int) -> tuple[bool, ...]:
    """``key`` with factor ``i`` off."""
    return (*key[:i], False, *key[i + 1 :])


def ablation_section(out: Mapping[str, Any]) -> list[str]:
    """Which part of SMC-PSO buys what: the table, and for each part, in every pairing
    of the others, on against off (Fisher's exact test on N_co, Mann–Whitney U or
    Wilcoxon on the steady error), Holm-adjusted over the pairings."""
    lines = ["## Ablation of SMC-PSO at 0.4 m/s", ""]
    lines.append(
        "| SMC initialisation | repair | warm start | runs | N_co / N_total | p_ca (%) [95 % CI] "
        "| steady_error [95 % CI] |"
    )
    lines.append("|---|---|---|---|---|---|---|")
    for r in out["rows"]:
        lines.append(
            "| "
            + " | ".join("on" if on else "off" for on in _switches(r))
            + f" | {r['runs']} | {r['N_co']} / {r['N_total']} "
            f"| {interval(r['p_ca'], r['p_ca_low'], r['p_ca_high'], 1)} "
            f"| {interval(r['steady_error'], r['steady_low'], r['steady_high'])} |"
        )
    cells = {_switches(c.cell.label): c for c in out.get("cells", ())}
    rows = {_switches(r): r for r in out["rows"]}
    findings = []
    for i, factor in enumerate(ABLATION_FACTORS):
        pairs = [
            (k, _off(k, i)) for k in sorted(cells, reverse=True) if k[i] and _off(k, i) in cells
        ]
        if not pairs:
            continue
        others = [n for n in ABLATION_FACTORS if n != factor]

        def pairing(key: tuple[bool, ...], skip: int = i, names: list[str] = others) -> str:
            rest = key[:skip] + key[skip + 1 :]
            return ", ".join(
                f"{n} {'on' if on else 'off'}" for n, on in zip(names, rest, strict=True)
            )

        rates = [(_corner_rate(rows[on]), _corner_rate(rows[off])) for on, off in pairs]
        collisions = holm_adjusted(
            [compare_rates(a, b) for a, b in rates if a is not None and b is not None]
        )
        if len(collisions) == len(pairs):
            details = "; ".join(
                f"{pairing(on)}: {c.describe(WINDOW)}"
                for (on, _), c in zip(pairs, collisions, strict=True)
            )
            findings.append(
                f"- *{factor} on lowers N_co* — {verdict(collisions, expected=-1)}: {details}."
            )
        steady = [steady_contrast(cells[on], cells[off]) for on, off in pairs]
        if all(c is not None for c in steady):
            judged = holm_adjusted([c for c in steady if c is not None])
            details = "; ".join(
                f"{pairing(on)}: {c.describe()}" for (on, _), c in zip(pairs, judged, strict=True)
            )
            findings.append(
                f"- *{factor} on lowers the steady error* — {verdict(judged, expected=-1)}: "
                f"{details}."
            )
        else:
            findings.append(
                f"- *{factor} on lowers the steady error* — **not shown** (a cell has fewer "
                "than 2 runs)."
            )
    if findings:
        lines += [
            "",
            "Each part on against off, in every pairing of the other two (Fisher's exact "
            "test on N_co with the windows as trials; Mann–Whitney U on the steady error; "
            "Holm-adjusted over the pairings of each line):",
            "",
            *findings,
        ]
    return lines


def fig9_section(out: Mapping[str, Any]) -> list[str]:
    """Fig. 9: solve time against M."""
    lines = ["## Fig. 9: per-vehicle solve time vs M", "", *_figure("fig9", out)]
    lines.append("| solver | M | median (ms) | p95 (ms) | components (ms) |")
    lines.append("|---|---|---|---|---|")
    for r in sorted(out["timing"], key=lambda r: (r["solver"], r["horizon"])):
        comps = ", ".join(
            f"{k[len('component_') : -3]} {v:.2f}"
            for k, v in r.items()
            if k.startswith("component_")
        )
        lines.append(
            f"| {r['solver']} | {r['horizon']} | {format_value(r['solve_median_ms'], 2)} "
            f"| {format_value(r['solve_p95_ms'], 2)} | {comps} |"
        )
    dt_ms = {c.cell.key: 1e3 * c.cell.scenario.controller.dt for c in out["cells"]}
    sentence = p95_sentence(out["timing"], dt_ms)
    if sentence:
        lines += ["", sentence]
    return lines


def p95_sentence(timing: Sequence[Mapping[str, Any]], dt_ms: Mapping[str, float]) -> str | None:
    """Whether every cell's p95 solve time is below its control step δt, as measured.

    Parameters
    ----------
    timing
        Timing rows (``cell``, ``solver``, ``horizon``, ``solve_p95_ms``: the median over
        the cell's runs of each run's 95th percentile).
    dt_ms
        δt of each cell (ms), by cell key.

    Returns
    -------
    str or None
        "Every p95 is below δt …, as the paper says" only when every measured p95 is;
        otherwise which cells reach or exceed δt and by how much. None when no cell
        has a measured p95.
    """
    measured = [r for r in timing if not math.isnan(r["solve_p95_ms"])]
    if not measured:
        return None
    steps = sorted({dt_ms[r["cell"]] for r in measured})
    step = f"δt = {steps[0]:g} ms" if len(steps) == 1 else "its cell's δt"

    def excess(r: Mapping[str, Any]) -> float:
        return float(r["solve_p95_ms"] - dt_ms[r["cell"]])

    over = sorted((r for r in measured if excess(r) >= 0), key=excess, reverse=True)
    if not over:
        worst = max(measured, key=lambda r: r["solve_p95_ms"])
        return (
            f"Every p95 is below {step} (largest {worst['solve_p95_ms']:.2f} ms, "
            f"{worst['solver']} at M = {worst['horizon']}), as the paper says."
        )
    cells = "; ".join(
        f"{r['solver']} at M = {r['horizon']} by {excess(r):.2f} ms ({r['solve_p95_ms']:.2f} ms)"
        for r in over
    )
    return (
        f"The p95 of {len(over)} of {len(measured)} cells is not below {step}, unlike what "
        f"the paper says: {cells}."
    )


def best_run_figures(result: StudyResult, cells: list[CellRuns], root: Path) -> list[str]:
    """Figs. 6, 7 and 10 from the best run of each method.

    The studies store traces, not whole results, so this **re-runs a simulation** per
    method at 0.4 m/s: the best run (lowest steady error) of its cell, from its stored
    seed, which reproduces it bit for bit (the report says whether it did).
    """

    lines = ["## Figs. 6, 7 and 10: the best run of each method at 0.4 m/s", ""]
    for method, (name, objective) in METHODS.items():
        chosen = [
            c
            for c in cells
            if method_of(c.cell.label) == method
            and c.cell.label.get("current.speed") == 0.4
            and c.summaries
        ]
        if not chosen:
            continue
        cell_runs = chosen[0]
        best = min(cell_runs.summaries, key=lambda s: s["steady_error"])
        run = simulate(cell_runs.cell.scenario, seed=best["seed"])
        stem = name.replace("-", "_") + ("_tracking" if objective == "tracking" else "")
        scale = min(1.0, run.time[-1] / 160.0)  # the paper's 60–110 s of 160 s
        figures = {
            f"fig6_{stem}.png": plot_trajectories(run),
            f"fig7_{stem}.png": plot_trajectories(run, window=(60.0 * scale, 110.0 * scale)),
            f"fig10_{stem}.png": plot_distances(run),
        }
        for name, fig in figures.items():
            save_png(mark_titles(fig, QUICK) if result.quick else fig, root / name, dpi=120)
        same = math.isclose(run.summary()["steady_error"], best["steady_error"], rel_tol=1e-12)
        lines.append(
            f"**{method}**, seed {best['seed']} (steady_error {best['steady_error']:.3f}, "
            f"min distance {best['min_distance']:.2f} m; re-simulated "
            f"{'bit for bit' if same else 'with a different result'}):"
        )
        lines += ["", " ".join(f"![{n}]({n})" for n in figures), ""]
    return lines


def write_paper_report(result: StudyResult, outputs: Mapping[str, Mapping[str, Any]]) -> None:
    """``report.md`` in the study folder."""
    root = result.root
    title = (
        f"# {result.spec.name}{QUICK}: a smoke test of the report, not the paper's results"
        if result.quick
        else f"# {result.spec.name}: the paper's results reproduced with rhc_toolbox"
    )
    lines = [title, ""]
    if result.quick:
        lines += [
            "**Quick mode** (`--quick`): every included study ran its `[quick]` settings "
            "(few runs of a shortened scenario); the numbers and verdicts below show that "
            "the pipeline works, not what the paper's methods achieve.",
            "",
        ]
    lines += [
        f"{sum(len(c.summaries) for c in result.cells)} runs in "
        f"{len(result.cells)} cells{' (quick mode)' if result.quick else ''}; "
        f"{result.computed} computed by this invocation, {result.failed} failed. "
        "Intervals are bootstrap (BCa) 95 % intervals over runs.",
        "",
    ]
    incomplete = [c for c in result.cells if not c.complete]
    if incomplete:
        lines += [f"**{len(incomplete)} cells are incomplete** (see `failed/`).", ""]
    if "table1" in outputs:
        lines += [*table1_section(outputs["table1"]["rows"]), ""]
    if "fig8" in outputs:
        lines += [*fig8_section(outputs["fig8"]), ""]
    if "ablation" in outputs:
        lines += [*ablation_section(outputs["ablation"]), ""]
    if "fig9" in outputs:
        lines += [*fig9_section(outputs["fig9"]), ""]
    if "table1" in outputs:
        lines += best_run_figures(result, list(outputs["table1"]["cells"]), root)
    mean = np.mean([len(c.summaries) for c in result.cells]) if result.cells else 0
    lines += ["", f"_Mean runs per cell: {mean:.1f}._", ""]
    if result.quick:
        lines = [f"{line}{QUICK}" if line.startswith("## ") else line for line in lines]
    text = "\n".join(lines)
    atomic_write(root / "report.md", lambda f: f.write(text.encode()))
