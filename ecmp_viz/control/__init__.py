"""ecmp_viz.control: 3D-DCM control layer (paper sections 2.3 and 5).

Modules:
    dcm: point relations of the 3D-DCM (eqs. 10, 12–18), tracking law (eq. 22), V̇ (eqs. 49–51).
    planner: closed-form DCM / eCMP / CoM reference from eCMP waypoints (eq. 19).
    ankle_qp: the ankle QP (eqs. 64–65), DAQP hot path and a cvxpy reference.
    recovery: the push-recovery law (eqs. 63–74) and ``recover_scenario`` (contract 1).
    step: the step strategy (eqs. 75–78) and the step-in-place trigger (sec. 5.2.2).
    gait, swing: footstep plans and their DCM reference (eq. 19), swing-foot trajectories.
    state: one frozen type per concept of a control tick (measurement, centroidal state,
        estimate, reference, balance output, gait tick, tick record).
    law, balance_law: the balance-law protocol; the paper's law (eqs. 63–74), the
        ankle-only variant and the eq. (22) stand-in.
    setup, controller: the controller's settings and standing posture; ``Controller.step``
        (estimator → gait scheduler → balance law → whole-body QP), free of MuJoCo.
    scheduler, step_adjust, step_trigger: gait phase and contact switching, eqs. (75)–(78)
        online, the step-in-place trigger.
"""
