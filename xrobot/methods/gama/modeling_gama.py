"""GAMA's networks: :class:`GamaModel`, the five networks for one source and one target domain
(state map f, action map g, source policy pi_x, target dynamics T_y, discriminator D) and the
functions composed from them, with the small helpers that build them (MLPs, activations, one-hots).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from torch import nn

from xrobot.methods.gama.configuration_gama import ACTIVATIONS, SOURCE, TARGET, GamaConfig
from xrobot.core.runtime import task_batch
from xrobot.errors import XRobotError, bad_choice

__all__ = ["GamaModel", "LEAKY_SLOPE"]

LEAKY_SLOPE = 0.2  # tf.nn.leaky_relu's default alpha, used by ermongroup/dail


def _activation(name: str) -> nn.Module:
    if name == "relu":
        return nn.ReLU()
    if name == "leaky_relu":
        return nn.LeakyReLU(LEAKY_SLOPE)
    if name == "mish":
        return nn.Mish()
    raise bad_choice("activation", name, ACTIVATIONS)


def _mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, act: str,
         out_act: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), _activation(act)]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


def _one_hot(k: torch.Tensor, n: int) -> torch.Tensor:
    # scatter, not F.one_hot: no k.max() read back to the host (a sync per call on GPU)
    return torch.zeros(k.shape[0], n, device=k.device).scatter_(1, k.long().unsqueeze(1), 1.0)


class GamaModel(nn.Module):
    """GAMA's five networks for one source (domain 0) and one target (domain 1) domain.

    Args:
        state_dims: ``[S_x, S_y]``, source then target state size.
        action_dims: ``[A_x, A_y]``.
        num_tasks: task ids of pi_x's (and the discriminator's) one-hot, proxy and target tasks.
        cfg: architecture fields of :class:`GamaConfig`.

    Inputs and outputs are in *normalised* state coordinates (``f`` maps normalised target states
    to normalised source states).
    """

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int,
                 cfg: GamaConfig | None = None):
        super().__init__()
        cfg = (cfg or GamaConfig()).validate()
        state_dims, action_dims = [int(s) for s in state_dims], [int(a) for a in action_dims]
        if len(state_dims) != 2 or len(action_dims) != 2:
            raise XRobotError(f"GAMA maps between exactly two domains; got state_dims="
                              f"{state_dims}, action_dims={action_dims}")
        if min(state_dims + action_dims) < 1 or num_tasks < 1:
            raise XRobotError(f"dimensions must be positive: state_dims={state_dims}, "
                              f"action_dims={action_dims}, num_tasks={num_tasks}")
        self.cfg = dataclasses.replace(cfg)
        self.state_dims, self.action_dims, self.num_tasks = state_dims, action_dims, int(num_tasks)
        self.num_domains = 2
        (sx, sy), (ax, ay) = state_dims, action_dims
        act = cfg.activation
        self.state_map = _mlp(sy, cfg.map_hidden, sx, act)                    # f: S_y -> S_x
        self.action_map = _mlp(ax, cfg.map_hidden, ay, act, nn.Tanh())        # g: A_x -> A_y
        self.policy_net = _mlp(sx + self.num_tasks, cfg.policy_hidden, ax,     # pi_x(s_x, k)
                               cfg.policy_activation, nn.Tanh())
        self.dynamics = _mlp(sy + ay, cfg.dyn_hidden, sy, act)                # T_y - s_y
        self.task_conditioned = cfg.task_conditioned_disc
        disc_in = 2 * sx + ax + (self.num_tasks if self.task_conditioned else 0)
        self.discriminator = _mlp(disc_in, cfg.disc_hidden, 1, act)           # D(s, a, s' [, k])

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def dims(self) -> dict[str, Any]:
        """What the constructor needs besides the config (stored in checkpoints)."""
        return {"state_dims": list(self.state_dims), "action_dims": list(self.action_dims),
                "num_tasks": self.num_tasks}

    def _tasks(self, k: int | torch.Tensor, n: int, device: torch.device) -> torch.Tensor:
        return task_batch(k, n, self.num_tasks, device)

    # -- the functions of the method --
    def f(self, s_y: torch.Tensor) -> torch.Tensor:
        """State map: target state -> source state."""
        return self.state_map(s_y)

    def g(self, a_x: torch.Tensor) -> torch.Tensor:
        """Action map: source action -> target action, in [-1, 1]."""
        return self.action_map(a_x)

    def policy(self, s_x: torch.Tensor, k: int | torch.Tensor) -> torch.Tensor:
        """Source policy ``pi_x(s_x, k)``, in [-1, 1]."""
        k = self._tasks(k, len(s_x), s_x.device)
        return self.policy_net(torch.cat([s_x, _one_hot(k, self.num_tasks)], dim=-1))

    def predict_next(self, s_y: torch.Tensor, a_y: torch.Tensor) -> torch.Tensor:
        """Target dynamics ``T_y(s_y, a_y) = s_y + net(s_y, a_y)``."""
        return s_y + self.dynamics(torch.cat([s_y, a_y], dim=-1))

    def discriminate(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor,
                     k: int | torch.Tensor | None = None) -> torch.Tensor:
        """Logit ``[N]`` that ``(s, a, s')`` is a real source-domain transition."""
        x = [s, a, s_next]
        if self.task_conditioned:
            if k is None:
                raise XRobotError("the discriminator is task-conditioned: pass the task ids k")
            x.append(_one_hot(self._tasks(k, len(s), s.device), self.num_tasks))
        return self.discriminator(torch.cat(x, dim=-1)).squeeze(-1)

    def fake_transition(self, s_y: torch.Tensor, k: int | torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(f(s_y), pi_x(f(s_y)), f(T_y(s_y, a_y^)), a_y^)`` with ``a_y^ = g(pi_x(f(s_y)))``."""
        s_x = self.f(s_y)
        a_x = self.policy(s_x, k)
        a_y = self.g(a_x)
        s_x_next = self.f(self.predict_next(s_y, a_y))
        return s_x, a_x, s_x_next, a_y

    def target_action(self, s_y: torch.Tensor, k: int | torch.Tensor) -> torch.Tensor:
        """Zero-shot target policy ``g(pi_x(f(s_y), k))``."""
        return self.g(self.policy(self.f(s_y), k))

    def encode(self, s: torch.Tensor, d: int) -> torch.Tensor:
        """State of domain ``d`` in GAMA's shared space, the (normalised) source state space:
        ``s`` itself for the source, ``f(s)`` for the target. The same signature as
        :meth:`xrobot.methods.latent.LatentPolicyModel.encode`, so alignment scores and latent pictures
        measure both methods alike (for GAMA the score is then that of ``f``, a direct map)."""
        if d == SOURCE:
            return s
        if d == TARGET:
            return self.f(s)
        raise bad_choice("domain", d, (SOURCE, TARGET))

    def forward(self, s: torch.Tensor, d: int, k: int | torch.Tensor) -> torch.Tensor:
        """Action for state ``s`` of domain ``d`` (0: ``pi_x(s)``; 1: ``g(pi_x(f(s)))``) in task k."""
        if d == SOURCE:
            return self.policy(s, k)
        if d == TARGET:
            return self.target_action(s, k)
        raise bad_choice("domain", d, (SOURCE, TARGET))
