"""ecmp_viz.control: 3D-DCM control layer (paper sections 2.3 and 5).

Modules:
    dcm: point relations of the 3D-DCM (eqs. 10, 12–18), tracking law (eq. 22), V̇ (eqs. 49–51).
    planner: closed-form DCM / eCMP / CoM reference from eCMP waypoints (eq. 19).
    ankle_qp: the ankle QP (eqs. 64–65), DAQP hot path and a cvxpy reference.
    recovery: the push-recovery law (eqs. 63–74) and ``recover_scenario`` (contract 1).
    step: the step strategy (eqs. 75–78) and the step-in-place trigger (sec. 5.2.2).
"""
