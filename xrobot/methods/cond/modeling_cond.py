"""Cond's network (Fig. 5): a Transformer encoder over a demonstration's (state, action) tokens,
a causal decoder over the agent's observations, one action per observation. Per-domain input and
output layers (the domains' state and action sizes may differ); pre-norm layers (App. C.4: the
activation comes after the normalisation), ReLU, learnt positions. The source domain's demos the
policy is conditioned on at test time (one per task) are buffers, so a checkpoint acts alone."""

from __future__ import annotations

import warnings

import numpy as np
import torch
from torch import nn

from xrobot.core.checkpoint import LoadedPolicy
from xrobot.errors import XRobotError

__all__ = ["CondModel", "LoadedCond", "EpisodicCond", "COND_KIND"]

COND_KIND = "xrobot.methods.cond"
SOURCE = 0


class CondModel(nn.Module):
    num_domains = 2

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg):
        super().__init__()
        self.state_dims, self.action_dims, self.num_tasks, self.cfg = list(state_dims), list(action_dims), num_tasks, cfg
        w = cfg.width
        self.demo_in = nn.ModuleList([nn.Linear(s + a, w) for s, a in zip(state_dims, action_dims)])
        self.obs_in = nn.ModuleList([nn.Linear(s, w) for s in state_dims])
        self.demo_pos = nn.Embedding(cfg.max_len, w)
        self.obs_pos = nn.Embedding(cfg.max_len, w)
        with warnings.catch_warnings():  # pre-norm layers cannot use nested tensors; torch says so on every build
            warnings.simplefilter("ignore", UserWarning)
            self.transformer = nn.Transformer(d_model=w, nhead=cfg.heads, num_encoder_layers=cfg.encoder_layers,
                                              num_decoder_layers=cfg.decoder_layers,
                                              dim_feedforward=cfg.feedforward, dropout=cfg.dropout,
                                              activation="relu", batch_first=True, norm_first=True)
        self.heads = nn.ModuleList([nn.Linear(w, a) for a in action_dims])
        # the source demo of each task the policy is given at test time (set_demos; length 0 = none)
        self.register_buffer("demo_states", torch.zeros(num_tasks, cfg.max_len, state_dims[SOURCE]))
        self.register_buffer("demo_actions", torch.zeros(num_tasks, cfg.max_len, action_dims[SOURCE]))
        self.register_buffer("demo_lengths", torch.zeros(num_tasks, dtype=torch.long))

    @property
    def device(self) -> torch.device:
        return self.demo_lengths.device

    def dims(self) -> dict:
        return {"state_dims": self.state_dims, "action_dims": self.action_dims, "num_tasks": self.num_tasks}

    def set_demos(self, demos: dict[int, tuple[np.ndarray, np.ndarray]]) -> None:
        """Store ``{task: (states, actions)}`` (normalised source states), cut to ``max_len``."""
        for task, (s, a) in demos.items():
            n = min(len(s), self.cfg.max_len)
            self.demo_states[task, :n] = torch.as_tensor(s[:n], dtype=torch.float32)
            self.demo_actions[task, :n] = torch.as_tensor(a[:n], dtype=torch.float32)
            self.demo_lengths[task] = n

    def encode(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        """A state's token embedding (what Table 1's score and the latent picture read)."""
        return self.obs_in[int(domain)](s)

    def memory(self, demo_s: torch.Tensor, demo_a: torch.Tensor, demo_pad: torch.Tensor,
               domain: int = SOURCE) -> torch.Tensor:
        """The encoder's output over demos ``[B, L, S]``, ``[B, L, A]`` (``demo_pad`` True = padding)."""
        pos = self.demo_pos(torch.arange(demo_s.shape[1], device=demo_s.device))
        x = self.demo_in[domain](torch.cat([demo_s, demo_a], -1)) + pos
        return self.transformer.encoder(x, src_key_padding_mask=demo_pad)

    def decode(self, memory: torch.Tensor, demo_pad: torch.Tensor, obs: torch.Tensor, obs_pad: torch.Tensor,
               domain: int) -> torch.Tensor:
        """Actions ``[B, T, A]``: action ``t`` from observations ``0..t`` (causal) and the demo."""
        t = obs.shape[1]
        y = self.obs_in[domain](obs) + self.obs_pos(torch.arange(t, device=obs.device))
        causal = nn.Transformer.generate_square_subsequent_mask(t, device=obs.device, dtype=torch.bool)
        h = self.transformer.decoder(y, memory, tgt_mask=causal, tgt_key_padding_mask=obs_pad,
                                     memory_key_padding_mask=demo_pad, tgt_is_causal=True)
        return torch.tanh(self.heads[domain](h))

    def forward_seq(self, demo_s, demo_a, demo_pad, obs, obs_pad, domain: int) -> torch.Tensor:
        return self.decode(self.memory(demo_s, demo_a, demo_pad), demo_pad, obs, obs_pad, domain)

    def task_memory(self, task: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The stored source demo of ``task`` through the encoder: ``(memory [1, L, W], pad [1, L])``."""
        n = int(self.demo_lengths[task])
        if n == 0:
            raise XRobotError(f"this Cond model holds no source demonstration of task {task}")
        pad = torch.zeros(1, n, dtype=torch.bool, device=self.device)
        return self.memory(self.demo_states[task:task + 1, :n], self.demo_actions[task:task + 1, :n], pad), pad

    def forward(self, s: torch.Tensor, domain: int, task: int) -> torch.Tensor:
        """One step with no history (each state its own episode start): the stateless fallback of
        ``LoadedPolicy.act``; rollouts use :class:`EpisodicCond`, which keeps the history."""
        memory, pad = self.task_memory(int(task))
        obs = s[:, None, :]
        return self.decode(memory.expand(len(s), -1, -1), pad.expand(len(s), -1), obs,
                           torch.zeros(len(s), 1, dtype=torch.bool, device=s.device), int(domain))[:, -1]


class EpisodicCond:
    """``act(obs [N, S], slots)`` for batched rollouts: each slot (an env) keeps its episode's
    observation history, which :meth:`reset` clears when the slot starts an episode."""

    def __init__(self, policy: "LoadedCond", domain: int, task: int):
        self.policy, self.domain, self.task = policy, int(domain), int(task)
        with torch.no_grad():
            self.memory, self.pad = policy.model.task_memory(self.task)
        self.history: dict[int, list[np.ndarray]] = {}

    def reset(self, slot: int) -> None:
        self.history[slot] = []

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, slots) -> np.ndarray:
        model, max_len = self.policy.model, self.policy.model.cfg.max_len
        s = self.policy.normalizers[self.domain].normalize(np.asarray(obs, np.float32))
        windows = []
        for row, slot in zip(s, slots):
            h = self.history.setdefault(int(slot), [])
            h.append(row)
            windows.append(h[-max_len:])
        t = max(len(w) for w in windows)
        batch = np.zeros((len(windows), t, s.shape[1]), np.float32)
        pad = np.ones((len(windows), t), bool)
        for i, w in enumerate(windows):
            batch[i, :len(w)], pad[i, :len(w)] = w, False
        dev = model.device
        out = model.decode(self.memory.expand(len(windows), -1, -1), self.pad.expand(len(windows), -1),
                           torch.from_numpy(batch).to(dev), torch.from_numpy(pad).to(dev), self.domain)
        last = torch.as_tensor([len(w) - 1 for w in windows], device=dev)
        return out[torch.arange(len(windows), device=dev), last].cpu().numpy()


class LoadedCond(LoadedPolicy):
    """A trained Cond model ready to act: :meth:`episodic` for rollouts (history kept per env);
    ``act`` (from :class:`~xrobot.core.checkpoint.LoadedPolicy`) is the history-less single step."""

    kind = COND_KIND

    def episodic(self, domain: int, task: int) -> EpisodicCond:
        return EpisodicCond(self, domain, task)
