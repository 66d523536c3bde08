"""GAMA (Kim et al. 2020, "Domain Adaptive Imitation Learning"), the paper's main zero-shot baseline.

Arrays only, like :mod:`xrobot.align` (never robosuite or ``maze``). Where the method learns a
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
  order as :func:`xrobot.align.align`, so the two methods' training loops compare like for like.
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
*normalised* :class:`~xrobot.align.data.DomainData`; the checkpoint stores the normalisers.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from xrobot.align.checkpoint import LoadedPolicy, read_payload, restore, write_payload
from xrobot.align.data import DomainData, Normalizer, check_domain_data
from xrobot.align.runtime import resolve_device, seed_everything
from xrobot.align.sampling import IndexStream, check_epoch_bounds, steps_per_epoch
from xrobot.align.train import frozen
from xrobot.errors import XRobotError, bad_choice

__all__ = ["GamaConfig", "GamaModel", "Transitions", "transitions", "train_gama", "fit_dynamics",
           "fit_source_policy", "align_maps", "adapt_policy", "per_phase_progress", "phase_records",
           "save_gama",
           "load_gama", "load_gama_payload", "LoadedGama", "GAMA_KIND", "GAMA_FORMAT_VERSION",
           "SOURCE", "TARGET", "PHASES"]

#: Domain ids: GAMA maps between exactly two domains, source 0 and target 1 (as xrobot.transfer).
SOURCE, TARGET = 0, 1
PHASES = ("dynamics", "policy", "align", "adapt")
GEN_LOSSES = ("nonsaturating", "minimax")
ACTIVATIONS = ("relu", "leaky_relu", "mish")
DEVICES = ("auto", "cpu", "cuda")
#: Fields that shape the networks; a checkpoint rebuilds the model from them.
ARCHITECTURE_FIELDS = ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden", "activation",
                       "policy_activation", "task_conditioned_disc")
GAMA_KIND = "xrobot.baselines.gama"
GAMA_FORMAT_VERSION = 1
LEAKY_SLOPE = 0.2  # tf.nn.leaky_relu's default alpha, used by ermongroup/dail

Progress = Callable[[dict], None]
History = dict[str, list[float]]


# -- configuration -------------------------------------------------------------------------------

@dataclass
class GamaConfig:
    """Hyper-parameters of GAMA's four phases. Plain data: saved in every checkpoint."""

    lam: float = 0.5
    """Weight of the generator (adversarial) term: f and g minimise ``L_BC + lam * L_gen``.
    App. C.4: swept 0.01-10, 0.5 used. 0 = BC-only maps (the discriminator still trains, so its
    accuracy shows how far the fake transitions are from the source domain's)."""

    lr: float = 1e-4
    """Adam learning rate of every optimiser (dynamics, policy, maps, discriminator). App. C.4."""

    batch_size: int = 256
    """Samples per step; in the align phase split evenly between source and target."""

    dynamics_epochs: int = 20
    """Passes over the target transitions to fit T_y (before alignment, as in GAMA)."""

    policy_epochs: int = 20
    """Passes over the source proxy-task demos to fit pi_x by BC (before alignment)."""

    align_epochs: int = 20
    """Passes of the alignment phase (over the larger of source transitions / target samples)."""

    adapt_epochs: int = 20
    """Passes over the source domain's target-task demos to fine-tune pi_x."""

    map_hidden: tuple[int, ...] = (200, 200)
    """Hidden layers of the state map f and of the action map g (dail: [200, 200]); () = affine."""

    disc_hidden: tuple[int, ...] = (64, 64)
    """Hidden layers of the discriminator on (s, a, s') (dail: [64, 64])."""

    dyn_hidden: tuple[int, ...] = (64, 64, 64)
    """Hidden layers of the target dynamics model T_y (dail: [64, 64, 64])."""

    policy_hidden: tuple[int, ...] = (256, 256, 256, 256, 256)
    """Hidden layers of the source policy pi_x: the method's common policy (5 x 256, App. C.3)."""

    activation: str = "leaky_relu"
    """Non-linearity of maps, discriminator and dynamics model (dail: leaky ReLU, slope 0.2)."""

    policy_activation: str = "relu"
    """Non-linearity of the source policy (the method's Maze2D choice)."""

    task_conditioned_disc: bool = True
    """Append the task one-hot to the discriminator's input (paper B.3 / Table 5)."""

    gen_loss: str = "nonsaturating"
    """``"nonsaturating"``: f, g minimise ``-log D(fake)`` (dail code, default); ``"minimax"``:
    ``log(1 - D(fake))``, the GAMA paper's objective verbatim (saturates while D wins)."""

    seed: int = 0
    """Seed of weight initialisation and batch sampling; a fixed seed is bit-identical on CPU."""

    device: str = "auto"
    """``"auto"`` (cuda when available, else cpu), ``"cpu"`` or ``"cuda"``."""

    max_steps_per_epoch: int | None = None
    """Cap on optimisation steps per epoch in every phase (smoke runs); ``None`` = full epochs."""

    min_steps_per_epoch: int | None = None
    """Floor on optimisation steps per epoch in every phase (``xrobot.align.AlignConfig``'s)."""

    def __post_init__(self) -> None:
        # JSON turns tuples into lists; keep tuples so configs compare equal after a round trip.
        for name in ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden"):
            value = getattr(self, name)
            if isinstance(value, list):
                setattr(self, name, tuple(value))

    def validate(self) -> "GamaConfig":
        """Raise :class:`XRobotError` naming the first bad field; return ``self`` when valid."""
        for name, value, choices in (("activation", self.activation, ACTIVATIONS),
                                     ("policy_activation", self.policy_activation, ACTIVATIONS),
                                     ("gen_loss", self.gen_loss, GEN_LOSSES),
                                     ("device", self.device, DEVICES)):
            if value not in choices:
                raise bad_choice(name, value, choices)
        for name in ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value):
                raise XRobotError(f"{name} must be a tuple of positive integers, got {value!r}")
        if not isinstance(self.batch_size, int) or isinstance(self.batch_size, bool) \
                or self.batch_size < 2:
            raise XRobotError(f"batch_size must be an integer >= 2 (it is split over the two "
                              f"domains), got {self.batch_size!r}")
        for name in ("dynamics_epochs", "policy_epochs", "align_epochs", "adapt_epochs"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise XRobotError(f"{name} must be a non-negative integer, got {value!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        if not self.lam >= 0:  # also rejects NaN
            raise XRobotError(f"lam must be >= 0, got {self.lam!r}")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise XRobotError(f"seed must be an integer, got {self.seed!r}")
        return self

    def check_architecture(self, model_cfg: "GamaConfig") -> None:
        """Raise if ``self`` describes a different network than ``model_cfg`` (the model's)."""
        diff = [f"{f}={getattr(self, f)!r} (model: {getattr(model_cfg, f)!r})"
                for f in ARCHITECTURE_FIELDS if getattr(self, f) != getattr(model_cfg, f)]
        if diff:
            raise XRobotError("config does not match the model's architecture: " + ", ".join(diff))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "GamaConfig":
        """Inverse of :meth:`to_dict`; unknown keys are an error (a typo must not pass silently)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise XRobotError(f"unknown GamaConfig field(s) {', '.join(unknown)}; "
                              f"valid fields: {', '.join(sorted(known))}")
        return cls(**data)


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
    each episode has no observed next state and is dropped (see the module docstring for why it is
    not repeated instead), so an episode of length L gives L - 1 transitions.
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


# -- networks --------------------------------------------------------------------------------------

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
        if isinstance(k, torch.Tensor):
            return k.to(device)
        if not 0 <= int(k) < self.num_tasks:
            raise bad_choice("task", k, range(self.num_tasks))
        return torch.full((n,), int(k), dtype=torch.long, device=device)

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
        :meth:`xrobot.align.LatentPolicyModel.encode`, so alignment scores and latent pictures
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


# -- training --------------------------------------------------------------------------------------

def _run_epochs(phase: str, epochs: int, steps: int, samples_per_step: int,
                metrics: tuple[str, ...], step: Callable[[], torch.Tensor],
                progress: Progress | None) -> History:
    """``epochs`` x ``steps`` calls of ``step`` (returning the metrics as one tensor); per-epoch
    means, summed on the device (one sync per epoch), into a history like xrobot.align's."""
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

    ``factory(phase)`` is called once, at a phase's first row, e.g. with xrobot.transfer's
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
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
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
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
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
        disc_opt.zero_grad(set_to_none=True)
        d_loss.backward()
        disc_opt.step()

        # 2. maps: imitate the target's proxy demos through the source policy, fool D
        bc = F.mse_loss(a_y, ta[j])
        with frozen(model.discriminator):
            gen = _gen_loss(model.discriminate(fs, fa, fs2, tk[j]), cfg.gen_loss)
            loss = bc + cfg.lam * gen if cfg.lam > 0 else bc
        map_opt.zero_grad(set_to_none=True)
        loss.backward()
        map_opt.step()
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
    :data:`PHASES`, each history a dict of per-epoch lists as in :func:`xrobot.align.align`.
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


# -- checkpoints -----------------------------------------------------------------------------------

class LoadedGama(LoadedPolicy):
    """A trained GAMA model ready to act: :class:`xrobot.align.LoadedPolicy`'s interface and its
    checks, over a :class:`GamaModel` (whose ``forward`` does the domain dispatch).

    ``act(state, domain, task)``: domain 1 (target) runs ``g(pi_x(f(s)))``, domain 0 (source)
    runs ``pi_x(s)``; raw states in (normalised here), actions in [-1, 1] out.
    """

    kind = GAMA_KIND


def _check_normalizers(model: GamaModel, normalizers: list[Normalizer]) -> None:
    if len(normalizers) != 2:
        raise XRobotError(f"need one normaliser per domain (source, target), got {len(normalizers)}")
    for d, (norm, dim) in enumerate(zip(normalizers, model.state_dims)):
        if norm.dim != dim:
            raise XRobotError(f"normaliser of domain {d} has {norm.dim} features, the model's "
                              f"state size is {dim}")


def save_gama(path: str | Path, model: GamaModel, cfg: GamaConfig, normalizers: list[Normalizer],
              meta: dict[str, Any] | None = None) -> Path:
    """Write a self-contained GAMA checkpoint (all five networks) to ``path``; returns the path.

    Plain data only (loads with ``torch.load(weights_only=True)``); ``kind`` is
    :data:`GAMA_KIND` so :func:`xrobot.baselines.load_policy` can tell it from the method's.
    """
    cfg.validate()
    cfg.check_architecture(model.cfg)
    _check_normalizers(model, normalizers)
    return write_payload(path, GAMA_KIND, GAMA_FORMAT_VERSION, model, cfg, normalizers, meta)


def load_gama_payload(payload: dict, path: str | Path = "<payload>",
                      device: str | torch.device = "cpu") -> LoadedGama:
    """Rebuild a :class:`LoadedGama` from an already loaded checkpoint ``payload``."""
    return restore(payload, GAMA_KIND, GAMA_FORMAT_VERSION, GamaConfig, GamaModel, LoadedGama,
                   path, device)


def load_gama(path: str | Path, device: str | torch.device = "cpu") -> LoadedGama:
    """Load a checkpoint written by :func:`save_gama`."""
    return load_gama_payload(read_payload(path), path, device)
