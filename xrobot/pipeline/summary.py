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


def training_charts(metrics: dict) -> list[tuple[str, dict]]:
    """One chart per training curve of the run's alignment and adaptation."""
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
        out.append((f"alignment: {title}", curves))
    if "encoder_grad_bc" in align:  # what pulls on the encoder (xrobot.align.train.encoder_gradients)
        out.append(("alignment: the encoder's gradient norm from BC and from lambda * L_align (one batch per epoch)",
                    {k: align[k] for k in ("encoder_grad_bc", "encoder_grad_align")}))
        out.append(("alignment: mean latent-state norm", {"latent_norm": align["latent_norm"]}))
    for key, title in (("bc_loss", "BC loss"), ("action_anchor_loss", "action anchor loss")):
        if key in adapt:
            out.append((f"adaptation: {title}", {key: adapt[key]}))
    if adapt.get("env_steps"):  # an RL adaptation's learning curve, one point per logged window
        every = adapt["env_steps"][0]
        for key, title in (("success_rate", "success rate"), ("episode_return", "episode return")):
            out.append((f"adaptation (RL): {title} of the last episodes, every {every} environment steps",
                        {key: adapt[key]}))
    return out


def summary_text(rows: list[tuple[str, object]]) -> str:
    return format_rows(rows)
