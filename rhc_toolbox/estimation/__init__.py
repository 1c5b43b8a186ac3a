"""Current estimators: truth, none, the paper's observer (Eq. 16) and the filterpy
Kalman filter, behind one predict/update protocol; they see only measurements. Imports
:mod:`rhc_toolbox.control` and below (in practice: config and world).
"""
