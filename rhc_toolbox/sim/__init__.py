"""The closed loop of Alg. 1: the plant (:mod:`.plant`), the fleet of controllers
(:mod:`.fleet`), the on-board sensing and estimators (:mod:`.sensing`) composed by
:mod:`.loop`; the per-step record declared once (:mod:`.record`), the run's result
(:mod:`.result`) and its metrics (Eq. 29, collisions). Imports the solvers, estimation,
stability and everything below.
"""
