"""GAMA (Kim et al. 2020, "Domain Adaptive Imitation Learning"), the paper's main zero-shot baseline.

Arrays only, like :mod:`xrobot.methods.latent` (never robosuite or ``maze``). Where the method learns a
shared latent space, GAMA learns *direct maps* between the two domains (x = source, y = target):

* a state map ``f: S_y -> S_x`` and an action map ``g: A_x -> A_y`` (the "MDP alignment");
* a source-domain policy ``pi_x(s_x, k)`` (task-conditioned, like the method's common policy);
* a target-domain dynamics model ``T_y(s_y, a_y) -> s_y'``, fitted first on target transitions;
* a discriminator ``D(s_x, a_x, s_x' [, k])`` on *source* transitions.

Training, in four phases (GAMA Alg. 1; the paper's Sec. 5.2 / App. C.4 protocol)::

    dynamics  fit T_y by MSE on the target domain's proxy-task transitions
    policy    fit pi_x by BC on the source domain's proxy-task demos (all proxy tasks, task id in)
    align     pi_x and T_y frozen; for target states s_y of task k build the fake source transition
                  s_x^ = f(s_y),  a_x^ = pi_x(s_x^, k),  s_x'^ = f(T_y(s_y, g(a_x^)))
              D learns real (source demo transitions) vs fake; f and g minimise
                  L_BC + lam * L_gen,   L_BC = || g(pi_x(f(s_y), k)) - a_y ||^2   (target proxy demos)
    adapt     fine-tune pi_x by BC on the source domain's target-task demos (maps untouched)

Zero-shot on the target domain: ``a_y = g(pi_x(f(s_y), k_target))``
(:meth:`GamaModel.target_action`; ``LoadedGama.act(state, domain=1, task)``).

Choices made, and why
---------------------
The paper (App. C.4) re-implemented GAMA "referring to the original paper and an official
implementation (ermongroup/dail)" and "followed the description in the paper" where they differed,
with adversarial coefficient 0.5 and learning rate 1e-4. So:

* **Real transitions are demo transitions** ``(s_x, a_x, s_x')`` (GAMA paper). The dail code feeds
  the discriminator ``s_x'`` predicted by a *source* dynamics model instead; we follow the paper, so
  no source dynamics model exists here.
* **BC term on** (GAMA paper, Alg. 1). The dail code multiplies it by 0 in its DDPG graph.
* **Loss = L_BC + lam * L_gen**, lam = 0.5 ("adversarial coefficient" of App. C.4; the same
  weighting as the method's eq. (2), so lam means the same thing in both).
* **Non-saturating generator loss** ``-log D(fake)`` (dail code) by default; ``gen_loss="minimax"``
  gives the paper's literal ``log(1 - D(fake))``. Both have the same fixed point; the literal form
  gives f and g almost no gradient while D wins easily -- the state of every early step here -- which
  is exactly why GANs use the non-saturating form (Goodfellow et al. 2014). We take this one
  deviation from "paper over code" on purpose; the field makes the literal form one flag away.
* **Discriminator after each step's fake batch, generator through the updated D** -- the same step
  order as :func:`xrobot.methods.latent.align`, so the two methods' training loops compare like for like.
* **Task-conditioned discriminator** (one-hot k appended), on by default: the paper's GAMA numbers
  (Tables 2, 5) use it and Table 5 has "GAMA (w/o task)" as the ablation.
* **Sizes from dail**: maps ``[200, 200]``, discriminator ``[64, 64]`` on ``(s, a, s')``, dynamics
  ``[64, 64, 64]``, leaky ReLU (slope 0.2, TensorFlow's default, which dail uses). The source policy
  uses the method's activation and common-policy size (5 x 256, ReLU), so that the two methods differ
  in how they transfer, not in policy capacity. PyTorch's default Linear init (dail: He init).
* **The dynamics model predicts the state change**: ``T_y(s, a) = s + net(s, a)`` on normalised
  states. Steps change the state little, so the residual form fits much faster than ``s'`` itself
  (dail predicts ``s'`` directly); the predicted state is the same object either way.
* **f's output is linear** (normalised source states are unbounded); g and pi_x end in tanh, because
  actions live in [-1, 1], as in the method's decoder.
* **Next states** come from ``DomainData.episode_starts`` (:func:`transitions`): the successor
  within the same episode. The last step of each episode has no successor and is *dropped* from the
  transition sets (not repeated: a repeated state would teach T_y that the last action does nothing
  and show D fake "frozen" source transitions as real). Target states for the fake batch and the BC
  term use every target sample, since their next state comes from T_y.
* **pi_x is fine-tuned on the target task in place** (the same task-conditioned network that the
  alignment used), with a fresh optimiser: the analogue of the method's adaptation phase. The maps do
  not depend on pi_x's weights, so the composition stays valid; proxy-task skills may degrade, which
  zero-shot transfer of the target task does not need.

Epochs are passes over data: dynamics over the target transitions, policy over the source proxy
samples, align over the larger of (source transitions, target samples) in batches of
``batch_size // 2`` per domain, adapt over the source target-task samples. All inputs are
*normalised* :class:`~xrobot.core.data.DomainData`; the checkpoint stores the normalisers.
"""

from __future__ import annotations

from xrobot.methods.gama.checkpoint_gama import (GAMA_FORMAT_VERSION, GAMA_KIND, LoadedGama, load_gama,
                                                 load_gama_payload, save_gama)
from xrobot.methods.gama.configuration_gama import (ACTIVATIONS, ARCHITECTURE_FIELDS, DEVICES, GEN_LOSSES, PHASES,
                                                    SOURCE, TARGET, GamaConfig)
from xrobot.methods.gama.modeling_gama import LEAKY_SLOPE, GamaModel
from xrobot.methods.gama.training_gama import (History, Progress, Transitions, adapt_policy, align_maps,
                                               fit_dynamics, fit_source_policy, per_phase_progress, phase_records,
                                               train_gama, transitions)
# private, but importable from here as it was from the single module (tests/test_gama.py uses it)
from xrobot.methods.gama.training_gama import _gen_loss  # noqa: F401

__all__ = ["GamaConfig", "GamaModel", "Transitions", "transitions", "train_gama", "fit_dynamics",
           "fit_source_policy", "align_maps", "adapt_policy", "per_phase_progress", "phase_records",
           "save_gama",
           "load_gama", "load_gama_payload", "LoadedGama", "GAMA_KIND", "GAMA_FORMAT_VERSION",
           "SOURCE", "TARGET", "PHASES",
           # the old single module's other public names, still importable from here
           "GEN_LOSSES", "ACTIVATIONS", "DEVICES", "ARCHITECTURE_FIELDS", "LEAKY_SLOPE",
           "Progress", "History"]
