"""Configuration: what a run is, as validated frozen data.

Owns the scenario dataclasses (:mod:`.scenario`), the structural parse of plain data
into them (:mod:`.parse`), the options dataclasses of every backend and estimator
(:mod:`.options`), the registry of specs that names them (:mod:`.registry`), generated
formations, graphs and initial poses (:mod:`.layout`) and the typed converter
(:mod:`.convert`). The bottom floor: imports only :mod:`rhc_toolbox.errors` and
:mod:`rhc_toolbox.files`.
"""
