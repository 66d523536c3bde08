"""IfO (the paper's App. C.4: Gupta et al. 2017 / Liu et al. 2018's context translation) as a
registered method, ``--method ifo``.

    align   random same-task demo pairs, one per domain, matched by DTW; encoders f, g and decoders
            trained on the matched states (shared feature, translation, reconstruction)
    adapt   DDPG in the target domain on the target task, reward
            ``-mean_tau ||g(s_y^t) - f(s_x,tau^t)||^2`` over the source's target-task demos

DTW compares the two demos' (normalised) states directly where the domains' states have one size
(Maze2D, Maze-D); on Maze-MR (point vs ant) it compares each state's first two normalised
components, its x-y position (our choice: the paper does not say what its DTW compared there).
On Maze2D the target's axes are swapped (and negated on OA), so DTW on the states themselves pairs
them by how their components evolve over time rather than by what they mean: the paper's literal
protocol, whose IfO alignment is its worst (Table 1: MSE 3.6-4.7). Gupta et al.'s refinement
(DTW again in the learnt feature space) is not in the paper's description and not done here.
Not zero-shot: the adaptation interacts with the target domain (``--env-steps``; paper 200k).

Its configuration, model and training are ``configuration_ifo``, ``modeling_ifo`` and
``training_ifo``; ``method_ifo`` registers it (this ``__init__`` loads nothing).
"""
