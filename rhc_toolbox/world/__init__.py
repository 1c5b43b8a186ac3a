"""The world the vehicles move in: kinematics (Eq. 1), geometry, the reference path,
the formation (Eq. 2), ocean currents (Eq. 30-31) and current fields, grid files, the
3-DOF hull of the dynamic plant and its low-level controller (:mod:`.hull`,
:mod:`.hull_control`), and the load-time checks that need them (:mod:`.checks`).
Imports :mod:`rhc_toolbox.config` and below.
"""
