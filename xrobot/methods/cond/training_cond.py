"""Cond's training (App. C.4): BC of the demonstration-conditioned policy on the proxy tasks. A
step draws ``batch_size`` agent trajectories of one domain (alternating source and target with
``agent_domains="both"``), gives each a random *source* demo of its task (another trajectory where
there is one) and regresses every step's action from the demo and the observations so far."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from xrobot.core.runtime import gradient_step, record_epoch
from xrobot.errors import XRobotError

__all__ = ["train_cond", "pad_batch", "COND_STATE_FILE"]

COND_STATE_FILE = "cond_state.pt"


def pad_batch(seqs: list[np.ndarray], device) -> tuple[torch.Tensor, torch.Tensor]:
    """``[B, T, F]`` zero-padded and the padding mask ``[B, T]`` (True = padding)."""
    t = max(len(s) for s in seqs)
    out = np.zeros((len(seqs), t, seqs[0].shape[1]), np.float32)
    pad = np.ones((len(seqs), t), bool)
    for i, s in enumerate(seqs):
        out[i, :len(s)], pad[i, :len(s)] = s, False
    return torch.from_numpy(out).to(device), torch.from_numpy(pad).to(device)


def _window(n: int, max_len: int, rng: np.random.Generator) -> slice:
    start = int(rng.integers(n - max_len + 1)) if n > max_len else 0
    return slice(start, start + max_len)


def train_cond(model, demos: list[tuple[np.ndarray, np.ndarray, int]],
               agents: list[list[tuple[np.ndarray, np.ndarray, int]]], cfg, state_file: str | Path | None = None,
               progress=None) -> dict:
    """Train ``model`` (normalised data) on ``agents[d]``'s trajectories ``(states, actions, task)``
    of domain ``d`` conditioned on ``demos`` (the source's, same tuples). Resumes after the last
    epoch saved in ``state_file`` (written after every epoch). Returns the per-epoch history."""
    from xrobot.core.sampling import steps_per_epoch

    by_task: dict[int, list[int]] = {}
    for i, (_, _, k) in enumerate(demos):
        by_task.setdefault(k, []).append(i)
    domains = [d for d, eps in enumerate(agents) if eps and (cfg.agent_domains == "both" or d == 1)]
    for d in domains:
        missing = sorted({k for _, _, k in agents[d]} - set(by_task))
        if missing:
            raise XRobotError(f"Cond needs a source demo of every task it imitates; none of tasks {missing}")
    if not domains:
        raise XRobotError("Cond has no agent trajectories to train on")
    device = model.device
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    history: dict[str, list] = {}
    first = 1
    state_file = Path(state_file) if state_file else None
    if state_file is not None and state_file.exists():
        blob = torch.load(state_file, map_location="cpu", weights_only=False)
        model.load_state_dict(blob["model"])
        opt.load_state_dict(blob["optimizer"])
        history, first = blob["history"], blob["epoch"] + 1
        rng = np.random.default_rng()
        rng.bit_generator.state = blob["rng"]
    else:
        rng = np.random.default_rng([cfg.seed, 5])
    n_agent = sum(len(agents[d]) for d in domains)
    steps = steps_per_epoch(n_agent, cfg.batch_size, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
    for epoch in range(first, cfg.epochs + 1):
        model.train()
        start, total = time.perf_counter(), 0.0
        for step in range(steps):
            d = domains[step % len(domains)]
            picks = rng.integers(len(agents[d]), size=min(cfg.batch_size, len(agents[d])))
            demo_s, demo_a, obs, act = [], [], [], []
            for i in picks:
                s, a, k = agents[d][i]
                pool = [j for j in by_task[k] if not (d == 0 and demos[j][0] is s)] or by_task[k]
                ds, da, _ = demos[pool[int(rng.integers(len(pool)))]]
                demo_s.append(ds[:cfg.max_len])
                demo_a.append(da[:cfg.max_len])
                w = _window(len(s), cfg.max_len, rng)
                obs.append(s[w])
                act.append(a[w])
            (ds, dpad), (da, _), (o, opad), (a, _) = (pad_batch(x, device) for x in (demo_s, demo_a, obs, act))
            pred = model.forward_seq(ds, da, dpad, o, opad, d)
            valid = (~opad).unsqueeze(-1).float()
            loss = ((pred - a) ** 2 * valid).sum() / (valid.sum() * a.shape[-1])
            total += gradient_step(opt, loss)
        row = {"bc_loss": total / steps, "epoch": epoch, "epochs": cfg.epochs, "steps": steps,
               "wall_s": time.perf_counter() - start}
        record_epoch(history, row)
        if state_file is not None:
            tmp = state_file.with_name(state_file.name + ".tmp")
            torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "history": history,
                        "epoch": epoch, "rng": rng.bit_generator.state}, tmp)
            tmp.replace(state_file)
        if progress is not None:
            progress(row)
    model.eval()
    return history
