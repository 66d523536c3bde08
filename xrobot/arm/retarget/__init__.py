"""Kinematic retargeting (``--method retarget``), a calibration row of the robot's joint-control
table: the source robot's own joint policy drives a shadow of the source robot kept in step with
the target robot, which follows the shadow's grip site by IK.

    method_retarget    the method's registration (imported by :mod:`xrobot.arm.transfer`)
    modeling_retarget  the source policy, its checkpoint and the loaded policy
    shadow             the kinematics: both robots' MuJoCo models, IK, the velocity model

It lives in the robot domain, not in :mod:`xrobot.methods`, because it needs both robots'
simulator models. This ``__init__`` loads nothing.
"""
