"""The parts of a run's summary and report that every domain shares, from its metrics alone."""

from __future__ import annotations

import numpy as np

from xrobot.report import format_rows

__all__ = ["method_label", "recipe_rows", "training_rows", "training_charts", "summary_text"]


def method_label(cfg: dict) -> str:
    """The method with the ablations and alternatives a run's config turns on."""
    label = str(cfg.get("method"))
    if cfg.get("align_loss", "adversarial") != "adversarial":
        label += f" ({cfg['align_loss']})"
    if not cfg.get("use_bc", True):
        label += " (no BC)"
    if not cfg.get("task_conditioned_disc", True):
        label += " (discriminator w/o task)"
    return label


def recipe_rows(cfg: dict) -> list[tuple[str, object]]:
    """The recipe a run took and which of its values the run overrode."""
    if not cfg.get("recipe"):
        return []
    over = cfg.get("recipe_overrides") or []
    return [("recipe", cfg["recipe"] + (f" (overridden: {', '.join(over)})" if over else ""))]


def training_rows(metrics: dict) -> list[tuple[str, object]]:
    """Rows on how the model was trained: a reused alignment, the discriminator's final accuracy,
    the training throughput, the wall time of every phase, and whether the run is incomplete."""
    rows: list[tuple[str, object]] = []
    ph = metrics.get("phases", {})
    align = ph.get("align", {})
    if "reused_from" in align:
        c = align["config"]
        rows.append(("alignment", f"reused from {align['reused_from']} (lam {c['lam']:g}, "
                                  f"{c.get('align_loss', 'adversarial')}; aligned in "
                                  f"{align.get('reused_seconds') or 0:.0f} s)"))
    history = align.get("history", {})
    if history.get("disc_accuracy"):
        rows.append(("final discriminator accuracy", f"{history['disc_accuracy'][-1]:.3f}"))
    tp = metrics.get("throughput") or {}
    if "matmul_gflops" in tp:
        rows.append(("alignment throughput", f"{tp['align_samples_per_s']:.0f} samples/s on {tp['device']} "
                     f"({tp['training_gflops']:.1f} GFLOP/s of {tp['matmul_gflops']:.1f} GFLOP/s float32 matmul)"))
    elif history.get("samples_per_s"):
        rows.append(("alignment throughput", f"{np.mean(history['samples_per_s']):.0f} samples/s"))
    curve = ph.get("adapt", {}).get("learning_curve")
    if curve:
        last = curve[-1]
        rows.append(("RL adaptation", f"{ph['adapt'].get('algorithm', 'rl').upper()}, {last['env_steps']} environment "
                                      f"steps, {last['episodes']} episodes; last episodes' success "
                                      f"{last['success_rate']:.2f}, return {last['episode_return']:.3g}"))
    for name, phase in ph.items():
        if isinstance(phase, dict) and "seconds" in phase:
            rows.append((f"{name} time", f"{phase['seconds']:.1f} s"))
    if metrics.get("incomplete"):
        rows.append(("status", "INCOMPLETE (interrupted)"))
    return rows


#: (history key, chart title) of the alignment curves, one chart each: their scales differ.
_ALIGN_CURVES = (("bc_loss", "BC loss"), ("adv_loss", "adversarial loss"), ("gen_loss", "generator loss"),
                 ("disc_loss", "discriminator loss"), ("disc_accuracy", "discriminator accuracy"),
                 ("anchor_loss", "gripper-position anchor loss"), ("action_anchor_loss", "action anchor loss"),
                 ("feature_loss", "feature loss (IfO)"), ("translation_loss", "translation loss (IfO)"),
                 ("tcc_loss", "TCC loss (XIRL)"))

#: One line per chart, printed under it: what the curve looks like when training is healthy (D is
#: the number of domains; lambda 0 trains no alignment term, so its discriminator wins, as it should).
HEALTHY = {
    "feature_loss": "Healthy: falls and levels off: IfO's encoders map both domains' states of a matched pair "
                    "to nearby features.",
    "translation_loss": "Healthy: falls and levels off: IfO's context translation predicts the target "
                        "domain's features from the source demo's; a plateau high above the feature loss means "
                        "the pairs DTW matched disagree.",
    "tcc_loss": "Healthy: falls well below its start (log of the sequence length at chance): XIRL's embedding "
                "cycles back to the same step across domains.",
    "rl_success_rate": "Healthy: rises from 0 as the RL policy learns to follow the aligned source demo "
                       "(App. C.4's tracking reward); flat at 0 to the end means the budget (--env-steps) is too small.",
    "rl_episode_return": "Healthy: rises and levels off; a return that rises while the success rate stays at 0 "
                         "is a policy that tracks the demo part of the way.",
    "bc_loss": "Healthy: falls fast, then levels off, and each domain's share (bc_loss_domain<d>) with it; "
               "a share that stays high is a robot the policy does not imitate.",
    "adv_loss": "Healthy with lambda > 0: stays low (the default confusion loss is 0 when the discriminator "
                "cannot tell the domains apart). At lambda 0 it is only measured, and a rise is expected.",
    "gen_loss": "Healthy: hovers around a steady level; a steady rise means the discriminator is winning "
                "and the mapping learns little from it.",
    "disc_loss": "Healthy with lambda > 0: near chance, ln D (0.69 for two domains). Falling towards 0 means "
                 "the latents give the domain away: expected at lambda 0.",
    "disc_accuracy": "Healthy with lambda > 0: near 1/D (0.5 for two domains). At lambda 0, and in the lambda 0 "
                     "twin, it goes to 1.0, as expected: nothing hides the domain.",
    "anchor_loss": "Healthy: falls towards 0 and stays there: the shared coordinates hold each robot's "
                   "gripper position.",
    "action_anchor_loss": "Healthy: falls towards 0: the policy's shared command matches each domain's action "
                          "anchors.",
    "encoder_grad": "Healthy with lambda > 0: both above 0, the alignment's within about ten times BC's; far "
                    "below it, lambda * L_align barely moves the encoder. At lambda 0 only BC pulls.",
    "latent_norm": "Healthy: settles at a steady level; steady growth, or a collapse towards 0, means the "
                   "encoder is dodging the alignment term by rescaling its latents.",
    "adapt_bc_loss": "Healthy: falls and levels off; a plateau well above the alignment's BC loss means the "
                     "new robot's encoder and decoder do not fit its demonstrations.",
}


def training_charts(metrics: dict) -> list[tuple[str, dict, str]]:
    """One chart per training curve of the run's alignment and adaptation: (title, series, what
    the curve looks like when training is healthy)."""
    ph = metrics.get("phases", {})
    align, adapt, twin = (ph.get(k, {}).get("history", {}) for k in ("align", "adapt", "align_no_adv"))
    out = []
    for key, title in _ALIGN_CURVES:
        if key not in align:
            continue
        curves = {key: align[key]}
        if key == "bc_loss":  # each domain's share: bc_loss_domain0 is the source's
            curves.update({k: v for k, v in align.items() if k.startswith("bc_loss_domain")})
        if key == "disc_accuracy" and twin.get("disc_accuracy"):
            curves["disc_accuracy (lam=0 twin)"] = twin["disc_accuracy"]
        out.append((f"alignment: {title}", curves, HEALTHY[key]))
    if "encoder_grad_bc" in align:  # what pulls on the encoder (xrobot.methods.latent.training_latent.encoder_gradients)
        out.append(("alignment: encoder gradient norm, from BC and from lambda * L_align (one batch per epoch)",
                    {k: align[k] for k in ("encoder_grad_bc", "encoder_grad_align")}, HEALTHY["encoder_grad"]))
        out.append(("alignment: mean latent-state norm", {"latent_norm": align["latent_norm"]}, HEALTHY["latent_norm"]))
    for key, title in (("bc_loss", "BC loss"), ("action_anchor_loss", "action anchor loss")):
        if key in adapt:
            out.append((f"adaptation: {title}", {key: adapt[key]},
                        HEALTHY["adapt_bc_loss" if key == "bc_loss" else key]))
    if adapt.get("env_steps"):  # an RL adaptation's learning curve, one point per logged window
        every = adapt["env_steps"][0]
        for key, title in (("success_rate", "success rate"), ("episode_return", "episode return")):
            out.append((f"adaptation (RL): {title} of the last episodes, every {every} environment steps",
                        {key: adapt[key]}, HEALTHY[f"rl_{key}"]))
    return out


def summary_text(rows: list[tuple[str, object]]) -> str:
    return format_rows(rows)
