"""CCA (Hotelling; the paper's App. C.4 protocol) as a registered method, ``--method cca``.

    align   sklearn CCA on the proxy tasks' trajectories of both domains, paired step by step
            (:func:`~xrobot.methods.cca.training_cca.paired_sequences`): affine maps ``f`` (source)
            and ``g`` (target) into the canonical space
    adapt   DDPG in the target domain on the target task, reward
            ``-mean_tau ||g(s_y^t) - f(s_x,tau^t)||^2`` over the source's target-task demos

Not zero-shot: the adaptation interacts with the target domain (``--env-steps``; paper 200k).

Its configuration, model and training are ``configuration_cca``, ``modeling_cca`` and
``training_cca``; ``method_cca`` registers it (this ``__init__`` loads nothing).
"""
