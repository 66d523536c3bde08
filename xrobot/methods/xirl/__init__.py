"""XIRL (Zakka et al. 2022; the paper's App. B.5 / C.4) as a registered method, ``--method xirl``.

    align   an embedding phi of both domains' states trained with TCC (cycle-back classification)
            on pairs of same-task proxy demos, one from each domain
    adapt   SAC in the target domain on the target task (App. C.4: 800k steps, lr 3e-4), reward
            ``-||phi(s) - goal|| / kappa``, the goal the mean embedding of the source's target-task
            demos' last states

Maze2D-O only, as in the paper: XIRL aligns states only, so Maze2D-OA is the same problem for it.
Not zero-shot: the adaptation interacts with the target domain (``--env-steps``).

Its configuration, model and training are ``configuration_xirl``, ``modeling_xirl`` and
``training_xirl``; ``method_xirl`` registers it (this ``__init__`` loads nothing).
"""
