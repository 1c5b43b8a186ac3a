"""End to end on the command line: study folders given to ``summarize``, corrupt and
foreign summaries, ``--resume`` into a folder that holds another study, ``--quick``
marked in every output, Ctrl-C during a study, an unreachable scheduler (issue 20).

Each case checks the exit code, the exact message and that nothing is written where
nothing should be.
"""

from __future__ import annotations

import concurrent.futures.process
import csv
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from rhc_toolbox.experiments import pool
from rhc_toolbox.experiments.study import run_study
from tests.helpers import HANG_GUARD_S, assert_one_line_error, run_cli

TINY = """\
name = "{name}"
base = "paper-square"
runs = {runs}
seed = {seed}
[set]
duration = 1.0
"solver.particles" = 6
"solver.generations" = 3
"solver.candidates" = 12
[[axis]]
path = "solver.name"
values = {solvers}
[[axis]]
path = "current.speed"
values = [0.2, 0.4]
[quick]
runs = 1
set = {{ duration = 0.6 }}
"""


def study_file(
    folder: Path,
    name: str = "tiny",
    runs: int = 2,
    seed: int = 7,
    solvers: str = '["pso", "smc-pso"]',
) -> Path:
    path = folder / f"{name}-{seed}-{runs}-{len(solvers)}.toml"
    path.write_text(TINY.format(name=name, runs=runs, seed=seed, solvers=solvers))
    return path


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file below ``root`` with its bytes (to show that nothing was written)."""
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def studies(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A full and a quick tiny study (4 cells), written once for this module."""
    base = tmp_path_factory.mktemp("studies")
    spec = study_file(base)
    full, quick = base / "full", base / "quick"
    run_study(spec, full, workers=1, progress=False)
    run_study(spec, quick, workers=1, quick=True, progress=False)
    return {"file": spec, "full": full, "quick": quick}


def table_rows(proc: subprocess.CompletedProcess[str]) -> list[list[str]]:
    """The body rows of the Markdown table ``summarize`` printed, split into cells."""
    lines = [line for line in proc.stdout.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in lines[1:]]


# --- summarize -------------------------------------------------------------------------


def test_summarize_a_study_folder_gives_one_row_per_cell(studies: dict[str, Path]) -> None:
    proc = run_cli("summarize", str(studies["full"]))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    rows = table_rows(proc)
    with (studies["full"] / "table.csv").open() as handle:
        table = list(csv.DictReader(handle))
    # the same cells, in the study table's order, with the study table's counts
    assert [(r[0], float(r[2]), r[7], r[8]) for r in rows] == [
        (t["solver.name"], float(t["current.speed"]), t["runs"], f"{t['N_co']} / {t['N_total']}")
        for t in table
    ]
    assert "quick" not in proc.stdout


def test_summarize_a_mixed_folder_of_runs_and_studies(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    shutil.copytree(studies["full"], tmp_path / "table1")
    single = tmp_path / "single-pso"
    small = ("duration=0.8", "solver.particles=6", "solver.generations=3")
    sets = [arg for item in small for arg in ("--set", item)]
    run = run_cli("run", "--solver", "pso", "--out", str(single), "--quiet", *sets)
    assert run.returncode == 0, run.stderr
    proc = run_cli("summarize", str(tmp_path))
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    rows = table_rows(proc)
    assert len(rows) == 5  # 4 study cells and the single run (another duration: its own row)
    assert sorted(r[7] for r in rows) == ["1", "2", "2", "2", "2"]
    # a run folder and a study folder named side by side give the same rows
    both = run_cli("summarize", str(tmp_path / "table1"), str(single))
    assert both.returncode == 0 and sorted(table_rows(both)) == sorted(rows)


def test_summarize_skips_a_truncated_and_a_foreign_summary_with_one_warning_each(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    root = tmp_path / "study"
    shutil.copytree(studies["full"], root)
    truncated = sorted((root / "runs").glob("*/0.json"))[0]
    truncated.write_text(truncated.read_text()[:40])
    foreign = tmp_path / "notes" / "summary.json"
    foreign.parent.mkdir()
    foreign.write_text('{"title": "my notes", "seed": 1}\n')
    proc = run_cli("summarize", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    warnings = proc.stderr.splitlines()
    assert len(warnings) == 2, proc.stderr
    assert warnings[0] == (
        f"rhc-toolbox: warning: skipped {foreign}: not a run summary (missing solver, "
        "collisions_per_window, collision_events, steady_error, mean_error, min_distance, "
        "solve_time_ms)"
    )
    assert warnings[1].startswith(
        f"rhc-toolbox: warning: skipped {truncated}: not valid JSON, truncated? ("
    )
    rows = table_rows(proc)
    assert len(rows) == 4 and sorted(r[7] for r in rows) == ["1", "2", "2", "2"]


def test_summarize_with_only_unreadable_summaries_is_an_error_after_the_warnings(
    tmp_path: Path,
) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "summary.json").write_text('{"solver": "pso", "se')
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "summary.json").write_text("[1, 2, 3]\n")
    proc = run_cli("summarize", str(tmp_path))
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert [line.split(": ")[1] for line in lines] == ["warning", "warning", "error"]
    assert lines[1] == (
        f"rhc-toolbox: warning: skipped {tmp_path / 'b' / 'summary.json'}: not a run summary "
        "(a JSON list, not an object)"
    )
    assert lines[2] == (
        "rhc-toolbox: error: paths: no run summary (summary.json, or a study's "
        f"runs/<cell>/<i>.json) found below {tmp_path} (2 skipped)"
    )


def test_summarize_an_empty_folder_is_one_line(tmp_path: Path) -> None:
    line = assert_one_line_error(run_cli("summarize", str(tmp_path)))
    assert line.endswith(f"found below {tmp_path}")


def test_summarize_says_a_quick_study_is_quick(studies: dict[str, Path]) -> None:
    proc = run_cli("summarize", str(studies["quick"]))
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first == (
        f"> {studies['quick']} holds the --quick study tiny: a smoke test, not its results."
    )
    assert [r[7] for r in table_rows(proc)] == ["1"] * 4


# --- --resume into a folder that holds another study ---------------------------------


def refused(proc: subprocess.CompletedProcess[str], before: dict[str, bytes], root: Path) -> str:
    line = assert_one_line_error(proc)
    assert snapshot(root) == before  # nothing written, nothing removed
    return line


def test_resume_into_another_study_is_refused_naming_both(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    root = tmp_path / "table"
    shutil.copytree(studies["full"], root)
    before = snapshot(root)
    other = study_file(tmp_path, name="other")
    line = refused(run_cli("study", str(other), "--resume", "--out", str(root)), before, root)
    assert re.fullmatch(
        rf"rhc-toolbox: error: --resume: {re.escape(str(root))} holds study 'tiny' "
        r"\(definition [0-9a-f]{8}\), not 'other' \(definition [0-9a-f]{8}\); use another --out",
        line,
    ), line
    # a bundled study into it: refused too
    line = refused(
        run_cli("study", "table1", "--quick", "--resume", "--out", str(root)), before, root
    )
    assert "holds study 'tiny'" in line and "not 'table1' (quick, definition" in line


def test_resume_with_other_cells_or_seed_or_mode_is_refused(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    root = tmp_path / "table"
    shutil.copytree(studies["full"], root)
    before = snapshot(root)
    edited = study_file(tmp_path, solvers='["pso", "smc-pso", "rhpso"]')  # one more value
    line = refused(run_cli("study", str(edited), "--resume", "--out", str(root)), before, root)
    assert line.endswith(": the study's cells or seed changed; use another --out"), line
    reseeded = study_file(tmp_path, seed=8)
    line = refused(run_cli("study", str(reseeded), "--resume", "--out", str(root)), before, root)
    assert "not 'tiny' (definition" in line and "cells or seed changed" in line
    quick = run_cli("study", str(studies["file"]), "--quick", "--resume", "--out", str(root))
    line = refused(quick, before, root)
    assert line.endswith(
        ": it ran without --quick; resume it without --quick or use another --out"
    ), line
    # without --resume: the folder is named with the study it holds
    line = refused(run_cli("study", str(studies["file"]), "--out", str(root)), before, root)
    assert line == (
        f"rhc-toolbox: error: --out: {root} already holds study 'tiny'; "
        "pass --resume to continue it"
    )


def test_resume_of_the_same_study_is_accepted_and_more_runs_extend_it(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    root = tmp_path / "table"
    shutil.copytree(studies["full"], root)
    again = run_cli("study", str(studies["file"]), "--resume", "--out", str(root), "--quiet")
    assert again.returncode == 0, again.stderr
    assert "4 cells, 0 runs computed" in again.stdout
    more = run_cli(
        "study", str(studies["file"]), "--resume", "--runs", "3", "--out", str(root), "--quiet"
    )
    assert more.returncode == 0, more.stderr
    assert "4 cells, 4 runs computed" in more.stdout


def test_a_folder_from_before_study_json_is_adopted_only_when_its_runs_are_this_studys(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    old = tmp_path / "old"
    shutil.copytree(studies["full"], old)
    (old / "study.json").unlink()  # as an older version left it
    before = snapshot(old)
    other = study_file(tmp_path, name="other", solvers='["rhpso"]')
    line = refused(run_cli("study", str(other), "--resume", "--out", str(old)), before, old)
    assert re.fullmatch(
        rf"rhc-toolbox: error: --resume: {re.escape(str(old))} holds runs without study.json "
        r"\(an older version's\) of 4 cells not in 'other' \(e\.g\. runs/[0-9a-f]{16}\); "
        r"use another --out",
        line,
    ), line
    # the same cells with another root seed: the stored runs are not this study's runs
    reseeded = tmp_path / "reseeded.toml"
    reseeded.write_text(studies["file"].read_text().replace("seed = 7", "seed = 8"))
    line = refused(run_cli("study", str(reseeded), "--resume", "--out", str(old)), before, old)
    assert "with other seeds than 'tiny' gives them" in line, line
    # its own study: continued (nothing recomputed) and study.json recorded
    ok = run_cli("study", str(studies["file"]), "--resume", "--out", str(old), "--quiet")
    assert ok.returncode == 0, ok.stderr
    assert "0 runs computed" in ok.stdout and (old / "study.json").exists()


# --- --quick in every output ---------------------------------------------------------


def test_quick_tables_say_quick_and_full_tables_do_not(studies: dict[str, Path]) -> None:
    quick = (studies["quick"] / "table.md").read_text().splitlines()
    assert quick[0] == "# tiny (quick)"
    assert quick[2] == (
        "**Quick mode** (`--quick`): 1 run per cell, duration = 0.6. "
        "A smoke test of the study, not its results."
    )
    full = (studies["full"] / "table.md").read_text()
    assert full.splitlines()[0] == "# tiny" and "quick" not in full.lower()
    for name in ("table.csv", "timing.csv"):
        for folder, mode in (("quick", "quick"), ("full", "full")):
            with (studies[folder] / name).open() as handle:
                rows = list(csv.DictReader(handle))
            assert len(rows) == 4 and {r["mode"] for r in rows} == {mode}
    again = [str(studies["file"]), "--quick", "--resume", "--quiet", "--out", str(studies["quick"])]
    line = run_cli("study", *again)
    assert line.stdout.startswith("study tiny (quick): 4 cells, 0 runs computed")


# --- Ctrl-C --------------------------------------------------------------------------

LONG = """\
name = "long"
base = "paper-square"
runs = 400
seed = 3
[set]
duration = 20.0
"solver.name" = "pso"
"solver.particles" = 6
"solver.generations" = 3
"""


def interrupt_study(
    tmp_path: Path, workers: int, group: bool, sig: int = signal.SIGINT
) -> tuple[int, str, Path, int]:
    """Start ``study`` on a long study in a session of its own, send ``sig`` once 2 runs
    are done (to the whole process group as a terminal's Ctrl-C does, or to the driver
    alone, as ``kill`` does); return the exit code, the output, the folder and the
    session's process group."""
    spec = tmp_path / "long.toml"
    spec.write_text(LONG)
    out = tmp_path / "out"
    args = ["study", str(spec), "--out", str(out), "--workers", str(workers)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rhc_toolbox.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=os.environ | {"PYTHONFAULTHANDLER": "1"},  # a hang's stacks, on SIGABRT
        start_new_session=True,  # its own process group, to signal or to look into
        # as from a terminal: SIGINT not ignored (a shell's background jobs ignore it)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    seen, deadline = b"", time.monotonic() + 120
    while time.monotonic() < deadline:
        chunk = os.read(proc.stderr.fileno(), 256)
        if not chunk:
            break
        seen += chunk
        # a tqdm bar ("| 2/400") or, stderr being a pipe, a plain line ("40/400 runs")
        done = [int(n) for n in re.findall(rb"(?:\| *|: )(\d+)/400", seen)]
        if done and max(done) >= 2:
            break
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    rest = ended(proc)[1]
    return proc.returncode, (seen + rest).decode(), out, proc.pid


def ended(proc: subprocess.Popen[bytes]) -> tuple[bytes, bytes]:
    """The rest of ``proc``'s stdout and stderr once it has ended; if it hangs (past
    :data:`HANG_GUARD_S`), a failure that shows where each of its threads waits."""
    try:
        return proc.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack
        stacks = proc.communicate()[1].decode()
        raise AssertionError(f"hangs after {HANG_GUARD_S:.0f} s:\n{stacks[-6000:]}") from None


def group_alive(pgid: int) -> bool:
    """Whether any process is left in process group ``pgid``."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover (a process of another user took the id)
        return True
    return True


@pytest.mark.parametrize(
    ("workers", "group", "sig", "code"),
    [
        (1, False, signal.SIGINT, 130),
        (2, True, signal.SIGINT, 130),
        (2, False, signal.SIGTERM, 143),  # `kill PID`: the driver alone gets it (issue 34)
    ],
    ids=["ctrl-c-serial", "ctrl-c-pool", "sigterm-pool"],
)
def test_ctrl_c_during_a_study_says_how_many_runs_are_kept(
    tmp_path: Path, workers: int, group: bool, sig: int, code: int
) -> None:
    exit_code, text, out, pgid = interrupt_study(tmp_path, workers, group, sig)
    assert exit_code == code, text[-800:]
    deadline = time.monotonic() + HANG_GUARD_S  # the workers were joined before the exit
    while group_alive(pgid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not group_alive(pgid), "a worker outlived the study"
    assert "Traceback" not in text
    lines = [line for line in text.replace("\r", "\n").splitlines() if "rhc-toolbox:" in line]
    assert len(lines) == 1, lines
    match = re.fullmatch(
        rf"rhc-toolbox: interrupted: (\d+) runs kept in {re.escape(str(out))}; "
        r"continue with --resume",
        lines[0],
    )
    assert match, lines
    kept = int(match.group(1))
    done = sorted((out / "runs").glob("*/[0-9]*.json"))
    assert kept == len(done) >= 2
    assert not [p for p in out.rglob(".*")]  # no staging files
    # --resume reuses exactly those: one more run per cell computes one run
    more = run_cli(
        "study",
        str(tmp_path / "long.toml"),
        "--resume",
        "--runs",
        str(kept + 1),
        "--out",
        str(out),
        "--quiet",
        "--workers",
        "1",
    )
    assert more.returncode == 0, more.stderr
    reused = len({int(p.stem) for p in done} & set(range(kept + 1)))
    assert f"{kept + 1 - reused} runs computed" in more.stdout, more.stdout


def sleep_through(seconds: float) -> None:
    """A pool task that takes ``seconds`` unless interrupted."""
    time.sleep(seconds)


def test_an_interrupted_pool_ends_its_workers_runs_without_killing_them() -> None:
    """Ctrl-C: the runs in flight and the ones the pool had queued end by KeyboardInterrupt
    (exit code 0, not the -15 of a kill, which can leave half a result in the pipe)."""
    executor = ProcessPoolExecutor(max_workers=2, initializer=pool._leave_ctrl_c_to_the_driver)
    futures = [executor.submit(pool._interruptible, sleep_through, HANG_GUARD_S) for _ in range(10)]
    while sum(f.running() for f in futures) < 2:
        time.sleep(0.05)
    processes = list(executor._processes.values())
    pool._stop_pool(executor)
    assert [p.exitcode for p in processes] == [0, 0]
    # beside the 2 running, the executor's call queue holds up to max_workers +
    # EXTRA_QUEUED_CALLS = 3 more, which cannot be cancelled (it once held 3: 6 − 2 − 2
    # failed under load); every other one is
    queued = 2 + concurrent.futures.process.EXTRA_QUEUED_CALLS
    assert sum(f.cancelled() for f in futures) >= 10 - 2 - queued
    for future in futures[:2]:
        assert isinstance(future.exception(timeout=HANG_GUARD_S), KeyboardInterrupt)


BIG_RESULTS = """\
import time
from rhc_toolbox.experiments import pool

def big(task):
    time.sleep(0.02)
    return b"x" * 8_000_000  # far more than a pipe holds: sent in many writes

outcomes = pool.pool_outcomes(list(range(200)), 2, big)
for _ in zip(range(3), outcomes):
    pass
outcomes.close()  # as when the caller's loop is left by Ctrl-C
print("stopped")
"""


def test_a_study_stopped_while_workers_send_results_back_exits(tmp_path: Path) -> None:
    """Stopping a pool whose workers are mostly sending large results: killing them then
    (as before) left the driver's reader waiting for the rest of a message for good, and
    the interpreter joins that reader at exit."""
    script = tmp_path / "big_results.py"
    script.write_text(BIG_RESULTS)
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=os.environ | {"PYTHONFAULTHANDLER": "1"},
    )
    out, err = ended(proc)
    assert proc.returncode == 0, err.decode()
    assert out == b"stopped\n"


# --- --scheduler ---------------------------------------------------------------------


def test_an_unreachable_scheduler_is_one_line_and_the_command_ends(
    studies: dict[str, Path], tmp_path: Path
) -> None:
    """The one-line error comes and the command ends (the 5 s connect timeout is the
    command's own; the subprocess timeout is a hang guard, not a speed check)."""
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    proc = run_cli(
        "study", str(studies["file"]), "--scheduler", "tcp://127.0.0.1:1", "--out", str(out),
        timeout=HANG_GUARD_S,
    )  # fmt: skip
    line = assert_one_line_error(proc)
    assert line == (
        "rhc-toolbox: error: --scheduler: cannot reach a dask scheduler at tcp://127.0.0.1:1: "
        "Timed out trying to connect to tcp://127.0.0.1:1 after 5 s"
    )
    assert not out.exists()
    bad = assert_one_line_error(
        run_cli("study", str(studies["file"]), "--scheduler", "nonsense", "--out", str(out))
    )
    assert bad == (
        "rhc-toolbox: error: --scheduler: cannot reach a dask scheduler at nonsense: "
        "missing port number in address 'nonsense'"
    )
    assert not out.exists()
