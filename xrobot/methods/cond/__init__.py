"""Cond, the Transformer demonstration-conditioned policy of the paper's Fig. 5 (App. C.4), as a
registered method, ``--method cond``.

    align   BC of the policy on the proxy tasks: a source demo of a task and an agent's trajectory
            of the same task (source or target domain) in, the agent's actions out
    (no adaptation: the policy cannot be updated with source-only demos of the target task, Sec. 4.2)

Zero-shot on the target domain: the target task's source-domain demo (one, stored in the
checkpoint) conditions the policy, which reads the target agent's own observation history.

Its configuration, model and training are ``configuration_cond``, ``modeling_cond`` and
``training_cond``; ``method_cond`` registers it (this ``__init__`` loads nothing).
"""
