"""The policy ``psi_d^-1(pi(phi_d(s), k))`` and the domain discriminator ``q(d | z, k)``.

Domains may differ in state size (Sawyer 32, UR5e 37) and action size, so the paper's "feed the
domain id to the encoder and the decoder" becomes *per-domain input layers* (and per-domain output
heads for the decoder) around a *shared trunk*. A per-domain first layer ``W_d s + b_d`` contains
the paper's shared-layer-with-one-hot-d ``W s + w_d`` as the special case ``W_d = W`` (``b_d``
plays the role of the one-hot column), so nothing the paper's network can represent is lost, and it
is the only option when ``S_d`` differ. The rest of each network is shared, which keeps most
parameters common to both domains, as in the paper's single network.

Domain ids are ints ``0..D-1``. Each method takes either one int (the whole batch is that domain,
the fast path the training loops use) or a ``[N]`` tensor of ids (the batch is grouped by domain,
each group goes through its own layers, results are put back in order).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import torch
from torch import nn

from xrobot.methods.latent.configuration_latent import AlignConfig
from xrobot.core.runtime import task_batch
from xrobot.errors import XRobotError, bad_choice

__all__ = ["LatentPolicyModel", "StateEncoder", "CommonPolicy", "ActionDecoder",
           "DomainDiscriminator", "COMPONENTS"]

#: The four parameter groups; the phases freeze/train them by these names.
COMPONENTS = ("encoder", "policy", "decoder", "discriminator")

Domain = int | torch.Tensor


def _activation(name: str) -> nn.Module:
    # In place: every activation follows a Linear layer, whose output nothing else reads (its
    # backward needs its input), and ReLU's backward reads only its own output. One tensor fewer
    # allocated and written per layer. (Mish's backward reads its input, so Mish is not in place.)
    if name == "relu":
        return nn.ReLU(inplace=True)
    if name == "mish":
        return nn.Mish()
    raise bad_choice("activation", name, ("relu", "mish"))


def _hidden_stack(width: int, n: int, act: str) -> list[nn.Module]:
    """``n`` times ``Linear(width, width) + act``."""
    layers: list[nn.Module] = []
    for _ in range(n):
        layers += [nn.Linear(width, width), _activation(act)]
    return layers


def _one_hot(k: torch.Tensor, n: int) -> torch.Tensor:
    # scatter instead of F.one_hot: F.one_hot reads k.max() back to the host, a sync per call on GPU.
    return torch.zeros(k.shape[0], n, device=k.device).scatter_(1, k.long().unsqueeze(1), 1.0)


class StateEncoder(nn.Module):
    """``phi(s, d) -> z``: per-domain input layer, shared trunk, optional final tanh."""

    def __init__(self, state_dims: list[int], cfg: AlignConfig):
        super().__init__()
        self.inputs = nn.ModuleList(nn.Linear(s, cfg.hidden) for s in state_dims)
        # enc_layers hidden layers in all: the per-domain input layer is the first of them.
        self.trunk = nn.Sequential(_activation(cfg.activation),
                                   *_hidden_stack(cfg.hidden, cfg.enc_layers - 1, cfg.activation),
                                   nn.Linear(cfg.hidden, cfg.latent_dim),
                                   *([nn.Tanh()] if cfg.tanh_components else []))

    def forward(self, s: torch.Tensor, d: int) -> torch.Tensor:
        return self.trunk(self.inputs[d](s))

    def forward_domains(self, states: list[torch.Tensor]) -> torch.Tensor:
        """``states[d]`` through domain ``d``'s input layer, then every row through the trunk at once."""
        return self.trunk(torch.cat([self.inputs[d](s) for d, s in enumerate(states)]))


class CommonPolicy(nn.Module):
    """``pi(z, k) -> a_z``, shared by all domains; the task id enters as a one-hot."""

    def __init__(self, num_tasks: int, cfg: AlignConfig):
        super().__init__()
        self.num_tasks = num_tasks
        self.net = nn.Sequential(nn.Linear(cfg.latent_dim + num_tasks, cfg.hidden),
                                 _activation(cfg.activation),
                                 *_hidden_stack(cfg.hidden, cfg.policy_layers - 1, cfg.activation),
                                 nn.Linear(cfg.hidden, cfg.latent_action_size),
                                 *([nn.Tanh()] if cfg.tanh_components else []))

    def forward(self, z: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([z, _one_hot(k, self.num_tasks)], dim=-1))


class ActionDecoder(nn.Module):
    """``psi^-1(a_z, d [, s]) -> a``: per-domain input layer, shared trunk, per-domain tanh head.

    With ``with_state`` (method ``ours-s``) the per-domain input layer sees ``[a_z, s_d]``.
    """

    def __init__(self, state_dims: list[int], action_dims: list[int], cfg: AlignConfig,
                 with_state: bool):
        super().__init__()
        self.with_state = with_state
        in_dims = [cfg.latent_action_size + (s if with_state else 0) for s in state_dims]
        self.inputs = nn.ModuleList(nn.Linear(i, cfg.hidden) for i in in_dims)
        self.trunk = nn.Sequential(_activation(cfg.activation),
                                   *_hidden_stack(cfg.hidden, cfg.dec_layers - 1, cfg.activation))
        self.heads = nn.ModuleList(nn.Linear(cfg.hidden, a) for a in action_dims)

    def forward(self, az: torch.Tensor, d: int, s: torch.Tensor | None = None) -> torch.Tensor:
        return self._head(self.trunk(self.inputs[d](self._input(az, s))), d)

    def forward_domains(self, latent_actions: list[torch.Tensor],
                        states: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """Domain ``d``'s batch through its input layer, every row through the trunk at once, then
        each domain's rows through its head: one action tensor per domain."""
        states = states if states is not None else [None] * len(latent_actions)
        hidden = self.trunk(torch.cat([self.inputs[d](self._input(az, s))
                                       for d, (az, s) in enumerate(zip(latent_actions, states))]))
        return [self._head(h, d) for d, h in enumerate(hidden.split([len(az) for az in latent_actions]))]

    def _input(self, az: torch.Tensor, s: torch.Tensor | None) -> torch.Tensor:
        if not self.with_state:
            return az
        if s is None:
            raise XRobotError("method 'ours-s' decodes from (a_z, s): pass the state s")
        return torch.cat([az, s], dim=-1)

    def _head(self, hidden: torch.Tensor, d: int) -> torch.Tensor:
        # Always tanh: actions live in [-1, 1] (paper C.3, "only the last layer of the decoder").
        return torch.tanh(self.heads[d](hidden))


class DomainDiscriminator(nn.Module):
    """``q(d | z [, k])``: logits over the ``D`` domains; task-conditioned per paper B.3."""

    def __init__(self, num_domains: int, num_tasks: int, cfg: AlignConfig):
        super().__init__()
        self.num_tasks = num_tasks
        self.task_conditioned = cfg.task_conditioned_disc
        in_dim = cfg.latent_dim + (num_tasks if self.task_conditioned else 0)
        self.net = nn.Sequential(nn.Linear(in_dim, cfg.disc_hidden), _activation(cfg.activation),
                                 *_hidden_stack(cfg.disc_hidden, cfg.disc_layers - 1,
                                                cfg.activation),
                                 nn.Linear(cfg.disc_hidden, num_domains))

    def forward(self, z: torch.Tensor, k: torch.Tensor | None = None) -> torch.Tensor:
        if self.task_conditioned:
            if k is None:
                raise XRobotError("the discriminator is task-conditioned: pass the task ids k")
            z = torch.cat([z, _one_hot(k, self.num_tasks)], dim=-1)
        return self.net(z)


class LatentPolicyModel(nn.Module):
    """Encoder, common policy, decoder and discriminator, built from dimensions and a config.

    Args:
        state_dims: state size of each domain, indexed by domain id (e.g. ``[32, 37]``).
        action_dims: action size of each domain (e.g. ``[4, 4]``; may differ).
        num_tasks: number of task ids (proxy tasks *and* target tasks: the policy's one-hot must
            have a slot for the target task before adaptation trains it).
        cfg: architecture fields of :class:`AlignConfig` are used here.

    Inputs are *normalised* states (see :class:`xrobot.core.data.Normalizer`); the checkpoint's
    :class:`~xrobot.core.checkpoint.LoadedPolicy` applies the normalisation for you.
    """

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int,
                 cfg: AlignConfig | None = None):
        super().__init__()
        cfg = (cfg or AlignConfig()).validate()
        state_dims, action_dims = [int(s) for s in state_dims], [int(a) for a in action_dims]
        if not state_dims or len(state_dims) != len(action_dims):
            raise XRobotError(f"need one state and one action size per domain, got "
                              f"state_dims={state_dims}, action_dims={action_dims}")
        if min(state_dims) < 1 or min(action_dims) < 1 or num_tasks < 1:
            raise XRobotError(f"dimensions must be positive: state_dims={state_dims}, "
                              f"action_dims={action_dims}, num_tasks={num_tasks}")
        self.cfg = dataclasses.replace(cfg)  # a private copy: later edits to cfg cannot desync it
        self.state_dims, self.action_dims, self.num_tasks = state_dims, action_dims, int(num_tasks)
        self.encoder = StateEncoder(state_dims, cfg)
        self.policy_net = CommonPolicy(self.num_tasks, cfg)
        self.decoder = ActionDecoder(state_dims, action_dims, cfg, with_state=cfg.method == "ours-s")
        self.discriminator = DomainDiscriminator(len(state_dims), self.num_tasks, cfg)

    # -- bookkeeping ---------------------------------------------------------------------------
    @property
    def num_domains(self) -> int:
        return len(self.state_dims)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def component(self, name: str) -> nn.Module:
        """The sub-network ``"encoder"``, ``"policy"``, ``"decoder"`` or ``"discriminator"``."""
        if name not in COMPONENTS:
            raise bad_choice("component", name, COMPONENTS)
        return self.policy_net if name == "policy" else getattr(self, name)

    def dims(self) -> dict[str, list[int] | int]:
        """What the constructor needs besides the config (stored in checkpoints)."""
        return {"state_dims": list(self.state_dims), "action_dims": list(self.action_dims),
                "num_tasks": self.num_tasks}

    # -- the four functions of the method --------------------------------------------------------
    def encode(self, s: torch.Tensor, d: Domain) -> torch.Tensor:
        """Latent state ``z = phi(s, d)``, ``[N, latent_dim]``."""
        return self._per_domain(lambda dom, m: self.encoder(s[m], dom), d, len(s), x=s)

    def policy(self, z: torch.Tensor, k: int | torch.Tensor) -> torch.Tensor:
        """Latent action ``a_z = pi(z, k)``; one network for every domain."""
        return self.policy_net(z, self._tasks(k, len(z), z.device))

    def decode(self, az: torch.Tensor, d: Domain, s: torch.Tensor | None = None) -> torch.Tensor:
        """Action ``psi^-1(a_z, d [, s])`` in [-1, 1]; ``s`` is needed (only) for ``ours-s``."""
        if isinstance(d, torch.Tensor) and len(set(self.action_dims)) > 1:
            if len(d.unique()) > 1:
                raise XRobotError(f"a batch mixing domains with different action sizes "
                                  f"{self.action_dims} cannot be one tensor; decode per domain")
            d = int(d[0])
        return self._per_domain(
            lambda dom, m: self.decoder(az[m], dom, None if s is None else s[m]), d, len(az),
            x=s if self.decoder.with_state else None)

    def encode_domains(self, states: list[torch.Tensor]) -> torch.Tensor:
        """Latent states of one batch per domain (``states[d]`` is domain ``d``'s, all domains in
        order), concatenated in that order: :meth:`encode` of each, with the shared trunk run once
        over all the rows (one matmul per layer instead of one per domain, and no sum of the
        domains' weight gradients after the backward pass). The same function; values agree to
        rounding."""
        self._check_batches(states, "states")
        return self.encoder.forward_domains(states)

    def decode_domains(self, latent_actions: list[torch.Tensor],
                       states: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """Actions of one batch of latent actions per domain (all domains in order; ``states``
        likewise, needed for ``ours-s``), one tensor per domain, since their action sizes may
        differ: :meth:`decode` of each, with the shared trunk run once (see :meth:`encode_domains`)."""
        self._check_batches(latent_actions, "latent actions")
        if states is not None:
            self._check_batches(states, "states")
        return self.decoder.forward_domains(latent_actions, states)

    def forward(self, s: torch.Tensor, d: Domain, k: int | torch.Tensor) -> torch.Tensor:
        """The full policy: action for state ``s`` of domain ``d`` in task ``k``."""
        return self.decode(self.policy(self.encode(s, d), k), d, s)

    def discriminate(self, z: torch.Tensor, k: int | torch.Tensor | None = None) -> torch.Tensor:
        """Domain logits ``[N, D]`` of ``q(d | z [, k])``; ``k`` is ignored if not task-conditioned."""
        tasks = None if k is None else self._tasks(k, len(z), z.device)
        return self.discriminator(z, tasks)

    # -- helpers ----------------------------------------------------------------------------------
    def _check_domain(self, d: int) -> int:
        if not 0 <= d < self.num_domains:
            raise bad_choice("domain", d, range(self.num_domains))
        return d

    def _check_batches(self, batches: list[torch.Tensor], what: str) -> None:
        if len(batches) != self.num_domains:
            raise XRobotError(f"need one batch of {what} per domain ({self.num_domains}), got {len(batches)}")
        if what == "states":
            for dom, s in enumerate(batches):
                self._check_state_size(dom, s)

    def _check_state_size(self, dom: int, s: torch.Tensor, hint: str = "") -> None:
        if s.shape[-1] != self.state_dims[dom]:
            raise XRobotError(f"domain {dom} states have {self.state_dims[dom]} features, got {s.shape[-1]}{hint}")

    def _tasks(self, k: int | torch.Tensor, n: int, device: torch.device) -> torch.Tensor:
        return task_batch(k, n, self.num_tasks, device)

    def _per_domain(self, fn: Callable[[int, slice | torch.Tensor], torch.Tensor], d: Domain,
                    n: int, x: torch.Tensor | None = None) -> torch.Tensor:
        """Run ``fn(domain, rows)`` for one int domain, or group a ``[N]`` id tensor by domain.

        ``x`` (the states, when the inputs are states) is checked against each domain's size.
        """
        ids = [int(d)] if not isinstance(d, torch.Tensor) else [int(v) for v in d.unique().tolist()]
        for dom in ids:
            self._check_domain(dom)
            if x is not None:
                self._check_state_size(dom, x, " (one tensor can mix domains only when their state sizes agree)")
        if not isinstance(d, torch.Tensor):
            return fn(ids[0], slice(None))
        d = d.to(self.device)
        out: torch.Tensor | None = None
        for dom in ids:
            rows = d == dom
            y = fn(dom, rows)
            if out is None:
                out = y.new_empty(n, y.shape[-1])
            out[rows] = y  # index_put is differentiable, so grouped batches train too
        if out is None:
            raise XRobotError("empty batch of domain ids")
        return out
