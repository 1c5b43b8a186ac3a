"""Regenerate the tour figures in ``docs/tour/`` (docs/guide.md, "Notebooks and figures"
section), each from the command the guide prints beside it.

Usage, from the repository root with the toolbox installed::

    .venv/bin/python docs/make_figures.py            # ~2 min on 2 cores
    .venv/bin/python docs/make_figures.py --runs 3   # runs per Fig. 8 cell (default 3)

1. ``rhc-toolbox run paper-square --solver smc-pso --seed 0 --out <tmp>/run --plot
   --animate`` → ``trajectories.png`` (Fig. 6), ``errors.png`` (e(t), Eq. 29),
   ``distances.png`` (Fig. 10) and ``animation.gif``;
2. ``rhc-toolbox study fig8 --runs 3 --out <tmp>/fig8`` → ``fig8.png`` (Fig. 8: mean
   e(t) over 3 runs per method, 10–90 % band);
3. :func:`rhc_toolbox.plots.plot_gain_regions` of the paper scenario →
   ``gain_regions.png``.

The run folders are temporary; only the figures are copied. PNGs are written at the
CLI's resolution (120 dpi) or 100 dpi; the GIF is one frame per second of the run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from rhc_toolbox import load_scenario
from rhc_toolbox.plots import plot_gain_regions

TOUR = Path(__file__).resolve().parent / "tour"
RUN = ("run", "paper-square", "--solver", "smc-pso", "--seed", "0", "--plot", "--animate")


def _cli(*args: str) -> None:
    """Run ``rhc-toolbox`` from the interpreter's environment, echoing the command."""
    exe = Path(sys.executable).with_name("rhc-toolbox")
    print("$ rhc-toolbox", " ".join(args), flush=True)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    subprocess.run([str(exe), *args], check=True, env=env)


def main(argv: list[str] | None = None) -> int:
    """Write every tour figure into ``docs/tour/``; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per Fig. 8 cell")
    args = parser.parse_args(argv)
    TOUR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp, "run")
        _cli(*RUN, "--out", str(run))
        for name in ("trajectories.png", "errors.png", "distances.png", "animation.gif"):
            shutil.copyfile(run / name, TOUR / name)
        study = Path(tmp, "fig8")
        _cli("study", "fig8", "--runs", str(args.runs), "--out", str(study))
        shutil.copyfile(study / "fig8.png", TOUR / "fig8.png")
    plot_gain_regions(load_scenario("paper-square")).savefig(TOUR / "gain_regions.png", dpi=100)
    for path in sorted(TOUR.iterdir()):
        print(f"{path.relative_to(TOUR.parent.parent)}  {path.stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
