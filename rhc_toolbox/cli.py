"""Command line: ``rhc-toolbox run``, ``replay``, ``study``, ``summarize``,
``compare-solvers``, ``check-gains``, ``bench``, ``list`` and ``--version`` (DESIGN.md §6;
``replay`` is beyond it, issue 33).

Bad input (an invalid scenario field, an unknown name, an output folder that cannot be
written) is reported in one line naming the field and what is allowed, with exit code 2
and nothing written; it is found before any solver is built or any run starts. ``check-gains``
exits 1 when a stability condition (Eq. 21, 24, 25) fails, naming it. Ctrl-C ends any
command with one line and exit code 130, SIGTERM likewise with exit code 143; outputs are
staged and moved into place only when complete, so nothing partial is left — except that
``study`` keeps every finished run for ``--resume`` and says how many (``interrupted: N
runs kept in DIR``). A full disk is one line and exit code 2, with nothing partial left.
Error lines are always one line: control characters are shown escaped.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO

from rhc_toolbox import __version__, solvers
from rhc_toolbox.config import registry
from rhc_toolbox.config.convert import seed_value
from rhc_toolbox.config.scenario import MAX_HORIZON, Scenario
from rhc_toolbox.errors import ScenarioError, StabilityWarning, StudyInterrupted, Terminated
from rhc_toolbox.estimation.estimators import available_estimators
from rhc_toolbox.files import check_writable, output_lock, staged_directory
from rhc_toolbox.scenarios import bundled, load_scenario, parse_assignment

EXIT_BAD_INPUT = 2
EXIT_CONDITION_FAILED = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
EXIT_TERMINATED = 143  # 128 + SIGTERM


def _scenario(args: argparse.Namespace) -> Scenario:
    overrides = dict(parse_assignment(item) for item in args.set or [])
    for key in ("solver", "estimator"):
        if getattr(args, key, None):
            overrides[f"{key}.name"] = getattr(args, key)
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    return load_scenario(args.scenario, **overrides)


RUN_FILES = ("result.npz", "summary.json")
COMPARE_FILES = ("compare.csv", "options.json", "compare.png", "convergence.png")


def _cmd_run(args: argparse.Namespace) -> int:
    from rhc_toolbox.plots.runs import FIGURE_FILES, animate, save_figures
    from rhc_toolbox.sim.loop import simulate
    from rhc_toolbox.sim.result import HEADLINE_KEYS

    scenario = _scenario(args)
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / f"{scenario.name}-{scenario.solver.name}-seed{scenario.seed}"
    )
    files = (
        *RUN_FILES,
        *(FIGURE_FILES if args.plot else ()),
        *(("animation.gif",) if args.animate else ()),
    )
    check_writable(out, "--out", files=files, staged=True)
    _announce_long_run(scenario)
    with output_lock(out, "--out"):
        result = simulate(scenario, progress=not args.quiet, diagnostics=args.diagnostics)
        with staged_directory(out) as staging:
            result.save(staging)
            names = list(RUN_FILES)
            if args.plot:
                names += [path.name for path in save_figures(result, staging)]
            if args.animate:
                names.append(animate(result, staging / "animation.gif").name)
    written = [out / name for name in names]
    summary = result.summary()
    brief = {k: summary[k] for k in HEADLINE_KEYS}
    print(json.dumps(brief, indent=2))
    for path in written:
        print(f"wrote {path}")
    return 0


def _announce_long_run(scenario: Scenario) -> None:
    """One line on stderr before a run estimated to take over a minute
    (:func:`~rhc_toolbox.experiments.budget.estimated_run_seconds`), as before a long
    compile: 10,000 particles × 10,000 generations should not start in silence."""
    from rhc_toolbox.experiments.budget import (
        ESTIMATE_NOTICE_SECONDS,
        SECONDS_PER_EVALUATION_STEP,
        describe_seconds,
        estimated_run_seconds,
    )

    seconds = estimated_run_seconds(scenario)
    if seconds is not None and seconds > ESTIMATE_NOTICE_SECONDS:
        print(
            f"rhc-toolbox: this run takes about {describe_seconds(seconds)} "
            f"({scenario.steps} steps × {scenario.vehicles.count} solves of "
            f"{seconds / (scenario.steps * scenario.vehicles.count):.3g} s, at "
            f"{SECONDS_PER_EVALUATION_STEP * 1e9:.0f} ns per evaluated horizon step; "
            "machines differ by 2×); Ctrl-C stops it with nothing written",
            file=sys.stderr,
            flush=True,
        )


def _load_run(folder: str) -> Any:
    """The run ``rhc-toolbox run`` wrote to ``folder``, or a one-line error."""
    from rhc_toolbox.sim.result import SimulationResult

    path = Path(folder)
    if not (path / "result.npz").is_file():
        raise ScenarioError(
            "RUN_DIR", f"{folder}: no result.npz (give a folder written by rhc-toolbox run)"
        )
    try:
        return SimulationResult.load(path)
    except (OSError, ValueError, KeyError) as error:  # truncated, foreign or older file
        raise ScenarioError("RUN_DIR", f"{folder}/result.npz cannot be read: {error}") from None


def _replay_line(label: str, result: Any, start: int, end: int) -> str:
    """One line on a run's steps ``start``..``end``: its closest approach and collisions."""
    dt = result.scenario.controller.dt
    events = [e for e in result.collision_events() if e.end >= start * dt and e.start <= end * dt]
    shown = ", ".join(
        f"vehicles {e.pair[0] + 1}-{e.pair[1] + 1} from {e.start:g} s ({e.min_distance:.3f} m)"
        for e in events
    )
    window = result.distances[start : end + 1]
    closest = float(window.min()) if window.size else float("nan")
    count = f"{len(events)} collision{'' if len(events) == 1 else 's'}"
    return f"{label}: closest approach {closest:.3f} m, {count}" + (f": {shown}" if shown else "")


def _cmd_replay(args: argparse.Namespace) -> int:
    from rhc_toolbox.sim.replay import Intervention, check_replay, replay

    recorded = _load_run(args.run_dir)
    changes: dict[str, Any] = {}
    for item in args.set or []:
        key, value = parse_assignment(item)
        if not key.startswith("solver."):
            raise ScenarioError(
                "--set", f"a replay changes [solver] options only, solver.KEY=VALUE (got {key!r})"
            )
        changes[key.removeprefix("solver.")] = value
    n = recorded.scenario.vehicles.count
    bad = sorted(set(args.vehicle or []) - set(range(1, n + 1)))
    if bad:
        raise ScenarioError("--vehicle", f"must be vehicles 1..{n} of the run (got {bad})")
    vehicles = None if not args.vehicle else tuple(sorted({v - 1 for v in args.vehicle}))
    if args.reseed is not None:
        seed_value(args.reseed, "--reseed")
    intervention = Intervention(
        solver=args.solver, changes=changes, vehicles=vehicles, reseed=args.reseed
    )
    check_replay(recorded, args.at, args.for_, intervention)  # before anything is built
    out = Path(args.out) if args.out else Path(args.run_dir) / f"replay-at{args.at:g}"
    check_writable(out, "--out", files=RUN_FILES, staged=True)
    with output_lock(out, "--out"):
        done = replay(recorded, args.at, args.for_, intervention, progress=not args.quiet)
        with staged_directory(out) as staging:
            done.result.save(staging)
    dt = recorded.scenario.controller.dt
    print(
        f"replay of {args.run_dir} from {done.start * dt:g} s to {done.end * dt:g} s "
        f"(steps {done.start}..{done.end - 1}); intervention: {intervention.describe()}"
    )
    print(_replay_line("recorded", recorded, done.start, done.end))
    print(_replay_line("replayed", done.result, done.start, done.end))
    differing = {name: count for name, count in done.differences().items() if count}
    if not differing:
        print("bit for bit: the replay equals the recording (solve times aside)")
    else:
        listed = ", ".join(f"{name} {count}" for name, count in differing.items())
        print(f"differs from the recording in: {listed} values")
    for name in RUN_FILES:
        print(f"wrote {out / name}")
    return 0


def _cmd_summarize(args: argparse.Namespace) -> int:
    from rhc_toolbox.experiments.report import (
        aggregate,
        find_summaries,
        markdown_table,
        quick_studies,
        read_summaries,
    )

    found = find_summaries(args.paths)
    summaries, skipped = read_summaries(found)
    for path, reason in skipped:
        print(f"rhc-toolbox: warning: skipped {path}: {reason}", file=sys.stderr)
    if not summaries:
        unread = f" ({len(skipped)} skipped)" if skipped else ""
        raise ScenarioError(
            "paths",
            "no run summary (summary.json, or a study's runs/<cell>/<i>.json) found below "
            f"{', '.join(args.paths)}{unread}",
        )
    for root, name in quick_studies(found):
        print(f"> {root} holds the --quick study {name}: a smoke test, not its results.\n")
    print(markdown_table(aggregate(summaries)))
    return 0


def _solver_list(text: str, flag: str) -> tuple[str, ...]:
    """Comma-separated backend names, each checked against the registry (``all``: every
    registered backend).

    Raises
    ------
    ScenarioError
        For ``flag`` when a name is unknown or repeated, or none is given.
    """
    if text == "all":
        return tuple(solvers.available())
    names = tuple(n for n in text.split(",") if n)
    unknown = [n for n in names if n not in solvers.available()]
    if unknown or not names:
        raise ScenarioError(
            flag,
            f"unknown {unknown[0]!r}; available: {', '.join(solvers.available())}"
            if unknown
            else f"name at least one of {', '.join(solvers.available())}",
        )
    twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if twice is not None:
        raise ScenarioError(flag, f"{twice!r} is named twice; name each backend once")
    return names


def _source_name(text: str) -> str:
    """The backend of ``--source``: exactly one registered name.

    Parameters
    ----------
    text
        The flag's value.

    Returns
    -------
    str
        The backend's name.

    Raises
    ------
    ScenarioError
        For ``--source`` when ``text`` is not one registered backend (``all``, a list or
        an unknown name).
    """
    if text not in solvers.available():
        raise ScenarioError(
            "--source",
            f"must be exactly one backend (got {text!r}); one of: {', '.join(solvers.available())}",
        )
    return text


def _cmd_compare(args: argparse.Namespace) -> int:
    from rhc_toolbox.experiments.budget import Budget
    from rhc_toolbox.experiments.compare import check_budgets, compare_solvers, snapshot_steps

    names = _solver_list(args.solvers, "--solvers")
    budgets = [Budget.parse(text, "--budget") for text in args.budget or ()]
    source = _source_name(args.source)
    scenario = _scenario(args)
    snapshot_steps(scenario.steps, args.snapshots)  # validate before any solver is built
    check_budgets(scenario, names, budgets, "--budget")  # ... and before the recording run
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-compare-{source}"
    files = (*COMPARE_FILES, *(("pareto.png",) if budgets else ()))
    check_writable(out, "--out", files=files, staged=True)
    with output_lock(out, "--out"):
        comparison = compare_solvers(
            scenario,
            names,
            args.snapshots,
            source,
            scenario.seed,
            progress=not args.quiet,
            budgets=budgets,
        )
        if budgets:  # {budget: {solver: options}}
            plain: Any = {
                b: {k: dict(v) for k, v in o.items()} for b, o in comparison.budget_options.items()
            }
        else:
            plain = {k: dict(v) for k, v in comparison.options.items()}
        with staged_directory(out) as staging:
            comparison.to_csv(staging / "compare.csv")
            (staging / "options.json").write_text(
                json.dumps(plain, indent=2) + "\n", encoding="utf-8"
            )
            comparison.plot().savefig(staging / "compare.png", dpi=120)
            comparison.plot_convergence(0).savefig(staging / "convergence.png", dpi=120)
            if budgets:
                comparison.plot_pareto().savefig(staging / "pareto.png", dpi=120)
    written = [out / name for name in files]
    print(comparison.table())
    for path in written:
        print(f"wrote {path}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from rhc_toolbox.experiments.bench import format_table, run_bench

    try:
        horizons = tuple(int(h) for h in args.horizons.split(","))
    except ValueError:
        raise ScenarioError(
            "--horizons", f"expected integers like 10,15,20 (got {args.horizons!r})"
        ) from None
    if any(not 1 <= h <= MAX_HORIZON for h in horizons):
        raise ScenarioError(
            "--horizons", f"every horizon must be in 1..{MAX_HORIZON} (got {args.horizons})"
        )
    backends = _solver_list(args.solvers, "--solvers")
    report = run_bench(horizons, backends, quick=args.quick, progress=not args.json)
    print(json.dumps(report, indent=2) if args.json else format_table(report))
    return 0


def _cmd_check_gains(args: argparse.Namespace) -> int:
    from rhc_toolbox.stability.gains import check_gains

    if args.samples < 0:
        raise ScenarioError("--samples", f"must be an integer ≥ 0 (got {args.samples})")
    seed_value(args.check_seed, "--seed")
    scenario = _scenario(args)
    report = check_gains(scenario, empirical_samples=args.samples, seed=args.check_seed)
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.table())
    if report.holds:
        return 0
    names = ", ".join(c.name for c in report.failures)
    print(f"rhc-toolbox: check-gains: failed: {names}", file=sys.stderr)
    return EXIT_CONDITION_FAILED


def _cmd_study(args: argparse.Namespace) -> int:
    from rhc_toolbox.experiments.study import run_study

    result = run_study(
        args.study,
        args.out or Path("runs") / f"study-{Path(args.study).stem}",
        runs=args.runs,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        quick=args.quick,
        progress=not args.quiet,
    )
    incomplete = [c for c in result.cells if not c.complete]
    print(
        f"study {result.spec.name}{' (quick)' if result.quick else ''}: {len(result.cells)} cells, "
        f"{result.computed} runs computed, {result.failed} failed, "
        f"{len(incomplete)} cells incomplete"
    )
    for name in ("report.md", "table.md"):
        if (result.root / name).exists():
            print(f"wrote {result.root / name}")
            break
    return 0 if not result.failed else 1


def _cmd_list(args: argparse.Namespace) -> int:
    from rhc_toolbox.experiments.studyfile import bundled_studies

    print("scenarios:  " + ", ".join(bundled()))
    print("studies:    " + ", ".join(bundled_studies()))
    for title, specs in (("solvers", registry.BACKENDS), ("estimators", registry.ESTIMATORS)):
        print(f"{title}:")
        width = max(len(spec.name) for spec in specs)
        for spec in specs:
            kind = "stochastic" if spec.stochastic else "deterministic"
            print(f"  {spec.name:<{width}}  {spec.description} [{kind}]")
    return 0


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows every option's default and keeps the example lines of an epilog.

    An option whose help already says its default in words (``(default: ...)``, e.g.
    "the scenario's") keeps that text; every other option with a default gets
    argparse's ``(default: VALUE)``.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = action.default is None or action.default is False
        if "(default:" in text or unset or action.default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def _example(*lines: str) -> str:
    """An epilog of example command lines."""
    return "example:\n" + "\n".join(f"  {line}" for line in lines)


SET_HELP = (
    "override a scenario field: KEY is a dotted path (solver.generations, "
    "controller.Q), VALUE is read as TOML (100, 0.5, true, [0.2, 0.2, 0.02], "
    '"text"); a value that is not valid TOML is kept as a string '
    "(solver.name=ipopt); repeat for several fields (default: the scenario's values)"
)


def build_parser() -> argparse.ArgumentParser:
    """The ``rhc-toolbox`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="rhc-toolbox",
        description="Receding-horizon formation control of USVs in ocean currents.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox run paper-square --solver smc-pso --out runs/paper --plot"),
    )
    parser.add_argument("--version", action="version", version=f"rhc-toolbox {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser(
        "run",
        help="simulate one scenario and write results",
        description="Simulate one scenario and write result.npz and summary.json.",
        formatter_class=HelpFormatter,
        epilog=_example(
            "rhc-toolbox run paper-square --solver ipopt --set duration=40 --out runs/ipopt"
        ),
    )
    run.add_argument(
        "scenario", nargs="?", default="paper-square", help="bundled name or TOML path"
    )
    run.add_argument(
        "--solver",
        help=f"backend: {', '.join(solvers.available())} (default: the scenario's solver.name)",
    )
    run.add_argument(
        "--estimator",
        help=f"current estimator: {', '.join(available_estimators())} "
        "(default: the scenario's estimator.name)",
    )
    run.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    run.add_argument("--out", help="output folder (default: runs/<scenario>-<solver>-seed<N>)")
    run.add_argument("--plot", action="store_true", help="write PNG figures (default: off)")
    run.add_argument("--animate", action="store_true", help="write animation.gif (default: off)")
    run.add_argument(
        "--quiet", action="store_true", help="no progress bar (default: a progress bar on stderr)"
    )
    run.add_argument(
        "--diagnostics",
        action="store_true",
        help="record the solvers' diagnostics (close steps, slack, convergence histories) "
        "(default: off)",
    )
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser(
        "replay",
        help="continue a recorded run from one instant with one thing changed",
        description="Replay a run folder from time --at for --for seconds: its first --at "
        "seconds re-run from its scenario and seed (the same bits), then, with --solver, "
        "--set solver.KEY=VALUE or --vehicle, one thing changed. Without a change the "
        "replay equals the recording bit for bit. Writes the replayed run (result.npz, "
        "summary.json) and says how it differs.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox replay runs/paper --at 20 --for 10 --set solver.repair=false"),
    )
    rep.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by rhc-toolbox run")
    rep.add_argument(
        "--at",
        type=float,
        required=True,
        help="the instant T (s), a multiple of δt (required: no default)",
    )
    rep.add_argument(
        "--for",
        dest="for_",
        type=float,
        help="how long to continue (s) (default: to the run's end)",
    )
    rep.add_argument("--solver", help="the backend to continue with (default: the run's)")
    rep.add_argument(
        "--set",
        action="append",
        metavar="solver.KEY=VALUE",
        help="a [solver] option to change at T, its value read as TOML (repeat for several) "
        "(default: none)",
    )
    rep.add_argument(
        "--vehicle",
        type=int,
        action="append",
        help="apply the change to this vehicle only, 1-based as reports number them "
        "(repeat for several) (default: every vehicle)",
    )
    rep.add_argument(
        "--reseed",
        type=int,
        metavar="N",
        help="re-draw the changed vehicles' solver random streams from N, nothing else "
        "(a perturbation control) (default: the recorded streams)",
    )
    rep.add_argument("--out", help="output folder (default: RUN_DIR/replay-at<T>)")
    rep.add_argument(
        "--quiet", action="store_true", help="no progress bar (default: a progress bar on stderr)"
    )
    rep.set_defaults(func=_cmd_replay)

    summ = sub.add_parser(
        "summarize",
        help="aggregate the summaries of many runs (run and study folders) into a table per cell",
        description="Aggregate the summaries of many runs (run and study folders) into a "
        "markdown table per cell.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox summarize runs/"),
    )
    summ.add_argument(
        "paths", nargs="+", help="run folders, study folders, parent folders or summary files"
    )
    summ.set_defaults(func=_cmd_summarize)

    comp = sub.add_parser(
        "compare-solvers",
        help="solve the same recorded snapshots with several backends",
        description="Solve the same recorded snapshots with several backends and compare "
        "cost, constraint violation and solve time (at equal budgets with --budget).",
        formatter_class=HelpFormatter,
        epilog=_example(
            "rhc-toolbox compare-solvers paper-square --solvers pso,smc-pso,ipopt "
            "--snapshots 20 --budget evaluations=2500"
        ),
    )
    comp.add_argument(
        "scenario", nargs="?", default="paper-square", help="bundled name or TOML path"
    )
    comp.add_argument(
        "--solvers",
        default=",".join(solvers.available()),
        help="comma-separated backends, or all (default: all)",
    )
    comp.add_argument(
        "--budget",
        action="append",
        metavar="evaluations=N|time=MS",
        help="compare at this budget per solve, converted into every backend's options "
        "(repeat for several; with three or more, pareto.png is the Pareto figure) "
        "(default: each backend's own options)",
    )
    comp.add_argument("--snapshots", type=int, default=50, help="K, snapshots to compare")
    comp.add_argument("--source", default="smc-pso", help="backend of the recording run")
    comp.add_argument(
        "--seed", type=int, help="seed of the recording run (default: the scenario's)"
    )
    comp.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    comp.add_argument("--out", help="output folder (default: runs/<scenario>-compare-<source>)")
    comp.add_argument(
        "--quiet", action="store_true", help="no progress bars (default: progress bars on stderr)"
    )
    comp.set_defaults(func=_cmd_compare)

    gains = sub.add_parser(
        "check-gains",
        help="check the stability conditions of Eq. 21, 24, 25 (exit 1 when one fails)",
        description="Check the stability conditions of Eq. 21, 24, 25 for a scenario's gains "
        "(exit 1 when one fails, naming it).",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox check-gains paper-square --set controller.K_x=0.5 --json"),
    )
    gains.add_argument(
        "scenario", nargs="?", default="paper-square", help="bundled name or TOML path"
    )
    gains.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    gains.add_argument(
        "--json", action="store_true", help="print one JSON object (default: a table)"
    )
    gains.add_argument(
        "--samples",
        type=int,
        default=2000,
        help="terminal states sampled in Ω for the empirical Eq. 18 check (0: skip)",
    )
    gains.add_argument(
        "--seed", dest="check_seed", type=int, default=0, help="seed of the random checks"
    )
    gains.set_defaults(func=_cmd_check_gains)

    bench = sub.add_parser(
        "bench",
        help="per-vehicle solve times, full-run time, memory",
        description="Per-vehicle solve times of every backend on the same snapshots, the "
        "full-run time and memory.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox bench --horizons 10,20 --solvers pso,smc-pso --json"),
    )
    bench.add_argument("--horizons", default="10,15,20,25,30", help="comma-separated M values")
    bench.add_argument(
        "--solvers",
        default=",".join(solvers.available()),
        help="comma-separated backends (default: every registered backend)",
    )
    bench.add_argument(
        "--json", action="store_true", help="print one JSON object (default: a table)"
    )
    bench.add_argument(
        "--quick",
        action="store_true",
        help="10 s scenario, small counts (default: the full paper scenario)",
    )
    bench.set_defaults(func=_cmd_bench)

    study = sub.add_parser(
        "study",
        help="Monte Carlo study over a grid of cells × seeds (resumable, parallel)",
        description="Monte Carlo study over a grid of cells × seeds (resumable, parallel); "
        "writes the runs and the study's report into --out.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox study fig8 --runs 3 --workers 2 --out runs/fig8"),
    )
    study.add_argument("study", help="bundled study (table1, fig8, ...) or a study TOML file")
    study.add_argument("--runs", type=int, help="runs per cell (default: the study's)")
    study.add_argument("--workers", type=int, help="local processes (default: one per core)")
    study.add_argument(
        "--scheduler",
        help="dask.distributed scheduler address (tcp://...) (default: none, local processes)",
    )
    study.add_argument("--out", help="study folder (default: runs/study-<name>)")
    study.add_argument(
        "--resume",
        action="store_true",
        help="continue: skip finished runs (default: off; an existing study folder is an error)",
    )
    study.add_argument(
        "--quick",
        action="store_true",
        help="few runs, a shortened scenario (default: the study's runs and scenario)",
    )
    study.add_argument(
        "--quiet", action="store_true", help="no progress bar (default: a progress bar on stderr)"
    )
    study.set_defaults(func=_cmd_study)

    lst = sub.add_parser(
        "list",
        help="list bundled scenarios, studies, solvers and estimators",
        description="List the bundled scenarios and studies, the registered solvers and "
        "estimators.",
        formatter_class=HelpFormatter,
        epilog=_example("rhc-toolbox list"),
    )
    lst.set_defaults(func=_cmd_list)
    return parser


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """Warnings as one line each on stderr, without the source location."""
    print(f"rhc-toolbox: warning: {message}", file=sys.stderr)


_LONG_NUMBER = re.compile(r"\d{41,}")


def one_line(text: str) -> str:
    """``text`` as one printable line: control characters (a newline in a name that
    would start a forged ``rhc-toolbox: error:`` line, a NUL) shown escaped, and a run of
    more than 40 digits shortened to its first and last digits and its length."""

    def shorten(match: re.Match[str]) -> str:
        digits = match.group()
        return f"{digits[:6]}…{digits[-3:]} ({len(digits)} digits)"

    printable = "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text
    )
    return _LONG_NUMBER.sub(shorten, printable)


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM's handler: :class:`Terminated`, unless an interrupt is already being
    cleaned up (a second signal then would break the clean-up it interrupts)."""
    if isinstance(sys.exc_info()[1], KeyboardInterrupt):
        return
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Take SIGTERM as :class:`Terminated` while a command runs (in the main thread of
    the main interpreter only, where Python allows a handler), then restore the old one."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rhc-toolbox`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings(), _sigterm_as_interrupt():
            warnings.simplefilter("default", StabilityWarning)
            warnings.showwarning = _show_warning
            return int(args.func(args))
    except ScenarioError as error:
        print(f"rhc-toolbox: error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except StudyInterrupted as interrupt:  # the finished runs are kept for --resume
        print(f"rhc-toolbox: interrupted: {interrupt}", file=sys.stderr)
        return EXIT_TERMINATED if interrupt.terminated else EXIT_INTERRUPTED
    except Terminated:
        print("rhc-toolbox: terminated; nothing partial was written", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("rhc-toolbox: interrupted; nothing partial was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # output piped into e.g. `head`, which closed it: not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as error:  # after BrokenPipeError, an OSError too
        if error.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        where = f" writing {error.filename}" if error.filename else ""
        print(
            f"rhc-toolbox: error: disk full{where}: {error.strerror}; nothing partial was "
            "written (a study keeps its finished runs for --resume)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
