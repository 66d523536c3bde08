"""GAMA's training: the source transitions it needs (:class:`Transitions`, :func:`transitions`),
its four phases (:func:`fit_dynamics`, :func:`fit_source_policy`, :func:`align_maps`,
:func:`adapt_policy`), :func:`train_gama` that runs them in order, and the helpers that turn its
per-phase histories into progress callbacks and run-directory records.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from xrobot.core.data import DomainData, check_domain_data
from xrobot.core.runtime import frozen, optimizer_step, resolve_device, seed_everything
from xrobot.core.sampling import IndexStream, steps_per_epoch
from xrobot.methods.gama.configuration_gama import GEN_LOSSES, PHASES, SOURCE, TARGET, GamaConfig
from xrobot.methods.gama.modeling_gama import GamaModel
from xrobot.errors import XRobotError, bad_choice

__all__ = ["Transitions", "transitions", "fit_dynamics", "fit_source_policy", "align_maps",
           "adapt_policy", "train_gama", "per_phase_progress", "phase_records", "Progress",
           "History"]

Progress = Callable[[dict], None]
History = dict[str, list[float]]


# -- data ------------------------------------------------------------------------------------------

@dataclass
class Transitions:
    """``(s, a, s')`` triples of one domain, with the task id of each."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    tasks: np.ndarray

    def __len__(self) -> int:
        return len(self.states)


def transitions(data: DomainData) -> Transitions:
    """Every step of ``data`` that has a successor in its episode, paired with that successor.

    Episodes are delimited by ``data.episode_starts`` (sorted, the first one 0). The last step of
    each episode has no observed next state and is dropped (see the package docstring,
    :mod:`xrobot.methods.gama`, for why it is not repeated instead), so an episode of length L
    gives L - 1 transitions.
    """
    if data.episode_starts is None:
        raise XRobotError(f"domain {data.domain}: GAMA needs next states, i.e. DomainData with "
                          f"episode_starts (DomainData.select_tasks drops them: select tasks on "
                          f"the demo arrays before building the DomainData)")
    n = len(data)
    starts = np.asarray(data.episode_starts, dtype=np.int64)
    if starts.ndim != 1 or len(starts) == 0 or starts[0] != 0 or starts[-1] >= n \
            or np.any(np.diff(starts) <= 0):
        raise XRobotError(f"domain {data.domain}: episode_starts must be strictly increasing "
                          f"indices in [0, {n}) beginning with 0, got {starts[:5].tolist()}...")
    has_next = np.ones(n, dtype=bool)
    has_next[np.append(starts[1:], n) - 1] = False  # each episode's last step
    idx = np.flatnonzero(has_next)
    if len(idx) == 0:
        raise XRobotError(f"domain {data.domain}: every episode has a single step; no transitions")
    if np.any(data.tasks[idx] != data.tasks[idx + 1]):
        raise XRobotError(f"domain {data.domain}: task id changes inside an episode; "
                          f"episode_starts do not match the data")
    return Transitions(data.states[idx], data.actions[idx], data.states[idx + 1], data.tasks[idx])


def _check_data(data: DomainData, role: str, domain: int, state_dim: int, action_dim: int,
                num_tasks: int) -> None:
    if data.domain != domain:
        raise XRobotError(f"{role} must be domain {domain}, got domain {data.domain}")
    check_domain_data(data, role, state_dim, action_dim, num_tasks)


def _tensors(device: torch.device, *arrays: np.ndarray) -> list[torch.Tensor]:
    return [torch.from_numpy(np.ascontiguousarray(a)).to(device) for a in arrays]


# -- training --------------------------------------------------------------------------------------

def _run_epochs(phase: str, epochs: int, steps: int, samples_per_step: int,
                metrics: tuple[str, ...], step: Callable[[], torch.Tensor],
                progress: Progress | None) -> History:
    """``epochs`` x ``steps`` calls of ``step`` (returning the metrics as one tensor); per-epoch
    means, summed on the device (one sync per epoch), into a history like xrobot.methods.latent's."""
    history: History = {}
    for epoch in range(1, epochs + 1):
        start = time.perf_counter()
        sums = None
        for _ in range(steps):
            values = step()
            sums = values if sums is None else sums + values
        means = (sums / steps).tolist()
        wall = time.perf_counter() - start
        row = {"phase": phase, "epoch": epoch, "epochs": epochs, **dict(zip(metrics, means)),
               "steps": steps, "samples": steps * samples_per_step, "wall_s": wall,
               "samples_per_s": steps * samples_per_step / wall}
        for key, value in row.items():
            if key != "phase":
                history.setdefault(key, []).append(value)
        if progress is not None:
            progress(row)
    return history


def per_phase_progress(factory: Callable[[str], Progress]) -> Progress:
    """One progress callback for :func:`train_gama` built from a callback *per phase*.

    ``factory(phase)`` is called once, at a phase's first row, e.g. with xrobot.arm.transfer's
    one-bar-per-callback ``_progress_bar``: ``per_phase_progress(lambda p: _progress_bar(p, on))``.
    """
    callbacks: dict[str, Progress] = {}

    def progress(row: dict) -> None:
        if row["phase"] not in callbacks:
            callbacks[row["phase"]] = factory(row["phase"])
        callbacks[row["phase"]](row)

    return progress


def phase_records(history: dict[str, History], seconds: float) -> dict[str, dict]:
    """``metrics["phases"]`` entries for a :func:`train_gama` call that took ``seconds``.

    The run directories of both transfer commands have an ``align`` and an ``adapt`` phase, as
    the method's do; GAMA's dynamics and source-policy pretraining count as alignment (recorded
    there under ``pretraining``), and adaptation's share is its own summed epoch wall time.
    """
    adapt_s = float(sum(history["adapt"].get("wall_s", [])))
    return {"align": {"seconds": seconds - adapt_s, "history": history["align"],
                      "pretraining": {k: history[k] for k in ("dynamics", "policy") if k in history}},
            "adapt": {"seconds": adapt_s, "history": history["adapt"]}}


def _rng(cfg: GamaConfig, phase: str) -> np.random.Generator:
    # one independent, seeded stream per phase: a phase's batches do not depend on earlier phases'
    return np.random.default_rng([cfg.seed, PHASES.index(phase)])


def _prepare(model: GamaModel, cfg: GamaConfig | None) -> tuple[GamaConfig, torch.device]:
    cfg = (cfg or model.cfg).validate()
    cfg.check_architecture(model.cfg)
    device = resolve_device(cfg.device)
    model.to(device)
    return cfg, device


def fit_dynamics(model: GamaModel, tgt_proxy: DomainData, cfg: GamaConfig | None = None,
                 progress: Progress | None = None) -> History:
    """Phase 1: fit ``T_y`` by MSE on the target domain's transitions (only T_y is trained).

    History: ``dyn_loss`` and, on the same batches, ``identity_loss`` (the MSE of predicting
    ``s' = s``: what the model must beat), plus ``steps, samples, wall_s, samples_per_s``.
    """
    cfg, device = _prepare(model, cfg)
    _check_data(tgt_proxy, "tgt_proxy", TARGET, model.state_dims[TARGET],
                model.action_dims[TARGET], model.num_tasks)
    tr = transitions(tgt_proxy)
    s, a, s2 = _tensors(device, tr.states, tr.actions, tr.next_states)
    batch = min(cfg.batch_size, len(tr))
    stream = IndexStream(len(tr), batch, _rng(cfg, "dynamics"))
    opt = torch.optim.Adam(model.dynamics.parameters(), lr=cfg.lr)
    model.train()

    def step() -> torch.Tensor:
        i = torch.from_numpy(stream.next()).to(device)
        loss = F.mse_loss(model.predict_next(s[i], a[i]), s2[i])
        optimizer_step(opt, loss)
        return torch.stack([loss.detach(), F.mse_loss(s[i], s2[i])])

    with frozen(model.state_map, model.action_map, model.policy_net, model.discriminator):
        return _run_epochs("dynamics", cfg.dynamics_epochs,
                           steps_per_epoch(len(tr), batch, cfg.max_steps_per_epoch,
                                           cfg.min_steps_per_epoch), batch,
                           ("dyn_loss", "identity_loss"), step, progress)


def _bc_policy(model: GamaModel, data: DomainData, cfg: GamaConfig, phase: str, epochs: int,
               progress: Progress | None, device: torch.device) -> History:
    _check_data(data, "source data", SOURCE, model.state_dims[SOURCE], model.action_dims[SOURCE],
                model.num_tasks)
    s, a, k = _tensors(device, data.states, data.actions, data.tasks)
    batch = min(cfg.batch_size, len(data))
    stream = IndexStream(len(data), batch, _rng(cfg, phase))
    opt = torch.optim.Adam(model.policy_net.parameters(), lr=cfg.lr)  # fresh for each phase
    model.train()

    def step() -> torch.Tensor:
        i = torch.from_numpy(stream.next()).to(device)
        loss = F.mse_loss(model.policy(s[i], k[i]), a[i])
        optimizer_step(opt, loss)
        return loss.detach().unsqueeze(0)

    with frozen(model.state_map, model.action_map, model.dynamics, model.discriminator):
        steps = steps_per_epoch(len(data), batch, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
        return _run_epochs(phase, epochs, steps, batch, ("bc_loss",), step, progress)


def fit_source_policy(model: GamaModel, src_proxy: DomainData, cfg: GamaConfig | None = None,
                      progress: Progress | None = None) -> History:
    """Phase 2: BC of ``pi_x`` on the source domain's proxy-task demos (task-conditioned)."""
    cfg, device = _prepare(model, cfg)
    return _bc_policy(model, src_proxy, cfg, "policy", cfg.policy_epochs, progress, device)


def adapt_policy(model: GamaModel, src_target: DomainData, cfg: GamaConfig | None = None,
                 progress: Progress | None = None) -> History:
    """Phase 4: fine-tune ``pi_x`` by BC on the source domain's target-task demos (fresh Adam)."""
    cfg, device = _prepare(model, cfg)
    return _bc_policy(model, src_target, cfg, "adapt", cfg.adapt_epochs, progress, device)


def _gen_loss(fake_logits: torch.Tensor, form: str) -> torch.Tensor:
    """The maps' adversarial term on the discriminator's logits of fake transitions."""
    if form == "nonsaturating":  # -log D(fake)
        return F.binary_cross_entropy_with_logits(fake_logits, torch.ones_like(fake_logits))
    if form == "minimax":  # log(1 - D(fake)) = -BCE(logit, 0)
        return -F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
    raise bad_choice("gen_loss", form, GEN_LOSSES)


def align_maps(model: GamaModel, src_proxy: DomainData, tgt_proxy: DomainData,
               cfg: GamaConfig | None = None, progress: Progress | None = None) -> History:
    """Phase 3 (GAMA Alg. 1): learn f and g against the discriminator, with pi_x and T_y frozen.

    One step: draw ``batch_size // 2`` source transitions (real) and as many target samples;
    build the fake transitions ``(f(s_y), pi_x(f(s_y), k), f(T_y(s_y, g(pi_x(f(s_y), k)))))``;
    (1) discriminator step, BCE of real -> 1, fake (detached) -> 0; (2) maps step on
    ``L_BC + lam * L_gen`` through the updated discriminator (frozen for it).

    History: ``bc_loss, gen_loss, disc_loss, disc_accuracy`` (accuracy of real and fake together,
    0.5 = chance, on each step's batch before the discriminator's update), ``steps, samples,
    wall_s, samples_per_s`` (samples = source + target samples).
    """
    cfg, device = _prepare(model, cfg)
    _check_data(src_proxy, "src_proxy", SOURCE, model.state_dims[SOURCE],
                model.action_dims[SOURCE], model.num_tasks)
    _check_data(tgt_proxy, "tgt_proxy", TARGET, model.state_dims[TARGET],
                model.action_dims[TARGET], model.num_tasks)
    real = transitions(src_proxy)
    rs, ra, rs2, rk = _tensors(device, real.states, real.actions, real.next_states, real.tasks)
    ts, ta, tk = _tensors(device, tgt_proxy.states, tgt_proxy.actions, tgt_proxy.tasks)
    per_domain = cfg.batch_size // 2
    rng = _rng(cfg, "align")
    real_stream = IndexStream(len(real), per_domain, rng)
    tgt_stream = IndexStream(len(tgt_proxy), per_domain, rng)
    steps = steps_per_epoch(max(len(real), len(tgt_proxy)), per_domain, cfg.max_steps_per_epoch,
                            cfg.min_steps_per_epoch)
    map_opt = torch.optim.Adam([*model.state_map.parameters(), *model.action_map.parameters()],
                               lr=cfg.lr)
    disc_opt = torch.optim.Adam(model.discriminator.parameters(), lr=cfg.lr)
    ones = torch.ones(per_domain, device=device)
    zeros = torch.zeros(per_domain, device=device)
    model.train()

    def step() -> torch.Tensor:
        i = torch.from_numpy(real_stream.next()).to(device)
        j = torch.from_numpy(tgt_stream.next()).to(device)
        fs, fa, fs2, a_y = model.fake_transition(ts[j], tk[j])

        # 1. discriminator: real source transitions vs (detached) fake ones
        real_logits = model.discriminate(rs[i], ra[i], rs2[i], rk[i])
        fake_logits = model.discriminate(fs.detach(), fa.detach(), fs2.detach(), tk[j])
        d_loss = (F.binary_cross_entropy_with_logits(real_logits, ones)
                  + F.binary_cross_entropy_with_logits(fake_logits, zeros))
        accuracy = ((real_logits > 0).float().mean() + (fake_logits < 0).float().mean()) / 2
        optimizer_step(disc_opt, d_loss)

        # 2. maps: imitate the target's proxy demos through the source policy, fool D
        bc = F.mse_loss(a_y, ta[j])
        with frozen(model.discriminator):
            gen = _gen_loss(model.discriminate(fs, fa, fs2, tk[j]), cfg.gen_loss)
            loss = bc + cfg.lam * gen if cfg.lam > 0 else bc
        optimizer_step(map_opt, loss)
        return torch.stack([bc.detach(), gen.detach(), d_loss.detach(), accuracy])

    # pi_x and T_y are fixed functions here: gradients flow through them to f and g only.
    with frozen(model.policy_net, model.dynamics):
        return _run_epochs("align", cfg.align_epochs, steps, 2 * per_domain,
                           ("bc_loss", "gen_loss", "disc_loss", "disc_accuracy"), step, progress)


def train_gama(src_proxy: DomainData, tgt_proxy: DomainData, src_target: DomainData,
               num_tasks: int, cfg: GamaConfig | None = None, progress: Progress | None = None
               ) -> tuple[GamaModel, dict[str, History]]:
    """Build a :class:`GamaModel` and run the four phases on *normalised* data.

    Args:
        src_proxy: source domain (0) demos of the proxy tasks, with ``episode_starts``.
        tgt_proxy: target domain (1) demos of the proxy tasks, with ``episode_starts``.
        src_target: source domain (0) demos of the target task (``episode_starts`` not needed).
        num_tasks: size of the task one-hot (proxy and target task ids must be below it).
        cfg: hyper-parameters; ``GamaConfig()`` (the paper's) by default.
        progress: called after every epoch of every phase with that epoch's row (a dict with
            ``phase`` in :data:`PHASES`, ``epoch``, ``epochs`` and the metrics).

    Returns the model (on ``cfg.device``) and ``{phase: history}`` for the phases of
    :data:`PHASES`, each history a dict of per-epoch lists as in :func:`xrobot.methods.latent.align`.
    """
    cfg = (cfg or GamaConfig()).validate()
    for data, role, domain in ((src_proxy, "src_proxy", SOURCE), (tgt_proxy, "tgt_proxy", TARGET),
                               (src_target, "src_target", SOURCE)):
        if data.domain != domain:
            raise XRobotError(f"{role} must be domain {domain}, got domain {data.domain}")
    if (src_target.state_dim, src_target.action_dim) != (src_proxy.state_dim,
                                                         src_proxy.action_dim):
        raise XRobotError(f"src_target has state/action sizes {src_target.state_dim}/"
                          f"{src_target.action_dim}, src_proxy {src_proxy.state_dim}/"
                          f"{src_proxy.action_dim}: both must be the source domain's")
    seed_everything(cfg.seed)
    model = GamaModel([src_proxy.state_dim, tgt_proxy.state_dim],
                      [src_proxy.action_dim, tgt_proxy.action_dim], num_tasks, cfg)
    history = {
        "dynamics": fit_dynamics(model, tgt_proxy, cfg, progress),
        "policy": fit_source_policy(model, src_proxy, cfg, progress),
        "align": align_maps(model, src_proxy, tgt_proxy, cfg, progress),
        "adapt": adapt_policy(model, src_target, cfg, progress),
    }
    model.eval()
    return model, history
