"""The controller's mathematics: the one symbolic RHC problem (Eq. 3-12,
:mod:`.problem`), desired motion bounds, reachability pruning, C code generation and the
lane code that evaluates the problem for many particles at once. Knows no solver.
Imports :mod:`rhc_toolbox.world` and below.
"""
