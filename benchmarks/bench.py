"""Benchmark harness entry point: ``python benchmarks/bench.py [--quick] [--json] ...``.

The same as ``rhc-toolbox bench``; the measurements live in :mod:`rhc_toolbox.experiments.bench`.
"""

from __future__ import annotations

import sys

from rhc_toolbox.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
