"""Experiments over many runs: compare-solvers, study files and the study runner,
tables and reports, the bench. Imports :mod:`rhc_toolbox.plots`, :mod:`rhc_toolbox.sim`
and below.
"""
