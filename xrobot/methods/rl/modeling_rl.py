"""What the RL-adapted baselines' checkpoints hold: a state map into a shared feature space (the
method's own) and the target-domain actor that RL trained (a copy of stable-baselines3's
deterministic actor, so the checkpoint is plain tensors and acts without stable-baselines3)."""

from __future__ import annotations

import torch
from torch import nn

from xrobot.core.checkpoint import LoadedPolicy
from xrobot.errors import XRobotError

__all__ = ["Actor", "TrackingModel", "LoadedTracking", "mlp", "SOURCE", "TARGET"]

SOURCE, TARGET = 0, 1


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, out: nn.Module | None = None) -> nn.Sequential:
    """Linear/ReLU layers ``in -> hidden... -> out`` (then ``out``, e.g. Tanh)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    if out is not None:
        layers.append(out)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """``tanh(MLP(s))``: stable-baselines3's DDPG actor (``mu``) and SAC's deterministic action
    (``tanh(mu(latent_pi(s)))``) have this shape; :meth:`copy_from` takes either's weights."""

    def __init__(self, state_dim: int, action_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp(state_dim, hidden, action_dim, nn.Tanh())

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return self.net(s)

    def copy_from(self, sb3_model) -> None:
        """The weights of a trained stable-baselines3 DDPG or SAC model's actor, layer by layer."""
        actor = sb3_model.actor
        if hasattr(actor, "latent_pi"):  # SAC: latent_pi's Linears, then mu (log_std is not the action)
            linears = [m for m in actor.latent_pi if isinstance(m, nn.Linear)] + [actor.mu]
        else:  # DDPG / TD3: mu = Linear, ReLU, ..., Linear, Tanh
            linears = [m for m in actor.mu if isinstance(m, nn.Linear)]
        mine = [m for m in self.net if isinstance(m, nn.Linear)]
        if [tuple(m.weight.shape) for m in mine] != [tuple(m.weight.shape) for m in linears]:
            raise XRobotError("the RL actor's layers do not match the checkpoint's actor")
        with torch.no_grad():
            for dst, src in zip(mine, linears):
                dst.weight.copy_(src.weight)
                dst.bias.copy_(src.bias)


class TrackingModel(nn.Module):
    """A baseline that adapts by RL: ``encode(s, domain)`` maps normalised states of either domain
    into its shared feature space (the alignment; Table 1's score and the latent picture read it),
    ``actor`` acts in the target domain (normalised target states in, actions in [-1, 1] out).

    Subclasses build the maps in ``__init__`` (from the dims and the config only, so that a
    checkpoint rebuilds them) and implement :meth:`encode`."""

    num_domains = 2

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg):
        super().__init__()
        self.state_dims, self.action_dims, self.num_tasks = list(state_dims), list(action_dims), int(num_tasks)
        self.cfg = cfg
        self.actor = Actor(state_dims[TARGET], action_dims[TARGET], tuple(cfg.actor_hidden))

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def dims(self) -> dict:
        return {"state_dims": self.state_dims, "action_dims": self.action_dims, "num_tasks": self.num_tasks}

    def encode(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, s: torch.Tensor, domain: int, task: int) -> torch.Tensor:
        if int(domain) != TARGET:
            raise XRobotError(f"{type(self).__name__} has a policy for the target domain only (domain {TARGET}): "
                              f"RL trained it there, for its target task; got domain {domain}")
        return self.actor(s)


class LoadedTracking(LoadedPolicy):
    """A trained RL baseline ready to act in the target domain (raw states in, normalised here).
    Its actor was trained for the run's target task: ``task`` is checked, not read."""

    kind = ""
    acts_on_source = False
    """No source-domain policy: a run's source-domain reference evaluation is skipped."""
