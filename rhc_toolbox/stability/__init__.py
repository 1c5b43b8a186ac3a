"""Section 3.1: the gain conditions of Eq. 18-25 (:mod:`.gains`) and the symbolic and
empirical Lyapunov checks (:mod:`.lyapunov`). Imports :mod:`rhc_toolbox.control` and
below.
"""
