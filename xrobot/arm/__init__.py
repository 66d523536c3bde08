"""The robot domain: robosuite Block Lifting on any supported arm, in one package.

    envs/        robots and their model fixes, the nine tasks, controllers, the state layout, XLift
    experts      the scripted mink-IK demonstrators (OSC and joint-position control)
    collect      resumable collection of their demos into robomimic HDF5 files
    evaluate     rollouts of a policy, outcomes, off-screen video
    diagnose     where a run's latent space puts the target robot's gripper
    transfer     the run config (``TransferConfig``), the pipeline's ``RobotDomain``, ``run_transfer``
    recipes      named bundles of transfer options
    tables       the robot's tables (``xrobot table``)
    cli          its commands (``xrobot collect``, ``transfer``, ``evaluate``, ``diagnose``, ``outcomes``)

Adding an arm or a task is a change inside this package. Import from the modules (this
``__init__`` loads nothing, so that task ids and robots cost no simulator import).
"""
