"""Root pytest configuration: notebooks run in quick mode unless told otherwise.

nbmake executes ``notebooks/*.ipynb`` in kernels that inherit this process's
environment; ``RHC_QUICK=1`` (documented in each notebook's first cell) keeps each under
a minute. Set ``RHC_QUICK=0`` to execute them with the paper's full settings.
"""

from __future__ import annotations

import os

os.environ.setdefault("RHC_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
