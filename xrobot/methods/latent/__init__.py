"""The paper's method (``ours``, ``ours-s``) as an array-only library: align latent spaces, adapt a
common policy. Its configuration is :class:`AlignConfig` (``configuration_latent``), its networks
``modeling_latent``, its two phases ``training_latent``, its checkpoints ``checkpoint_latent``, its
registration ``method_latent``; the toolkit it shares with every method is :mod:`xrobot.core`.

Knows arrays, domain ids and task ids only -- never robosuite or ``maze``. Typical use::

    from xrobot.core.data import fit_normalizers

    norms = fit_normalizers(domains)                         # one per domain, stored in checkpoints
    data = [n.apply(d) for n, d in zip(norms, domains)]      # the model trains on normalised states
    model = LatentPolicyModel([32, 37], [4, 4], num_tasks=9, cfg=cfg)
    align(model, data, cfg)                                  # proxy tasks, all domains
    adapt(model, norms[0].apply(source_target_task), cfg)    # target task, source domain only
    save_checkpoint("run/model.pt", model, cfg, norms, meta={"robots": ["Sawyer", "UR5e"]})
    load_checkpoint("run/model.pt").act(state, domain=1, task=target)   # zero-shot on domain 1
"""

from xrobot.methods.latent.bench import matmul_gflops, measure_throughput, training_flops_per_sample
from xrobot.methods.latent.checkpoint_latent import (ALIGNED_FILE, CHECKPOINT_KIND, FORMAT_VERSION, check_alignment,
                                                     load_checkpoint, read_alignment_meta, resumable_alignment,
                                                     resumed_alignment_record, reused_alignment_record,
                                                     save_alignment, save_checkpoint)
from xrobot.methods.latent.configuration_latent import AlignConfig
from xrobot.methods.latent.modeling_latent import LatentPolicyModel
from xrobot.methods.latent.state import ALIGN_STATE_FILE, alignment_phase, read_align_state, saved_align_epochs
from xrobot.methods.latent.training_latent import adapt, align

__all__ = [
    "AlignConfig",
    "LatentPolicyModel",
    "align",
    "adapt",
    "save_checkpoint",
    "load_checkpoint",
    "CHECKPOINT_KIND",
    "FORMAT_VERSION",
    "ALIGNED_FILE",
    "save_alignment",
    "read_alignment_meta",
    "check_alignment",
    "reused_alignment_record",
    "resumable_alignment",
    "resumed_alignment_record",
    "ALIGN_STATE_FILE",
    "read_align_state",
    "saved_align_epochs",
    "alignment_phase",
    "matmul_gflops",
    "measure_throughput",
    "training_flops_per_sample",
]
