"""The paper's method as an array-only library: align latent spaces, adapt a common policy.

Knows arrays, domain ids and task ids only -- never robosuite or ``maze``. Typical use::

    norms = fit_normalizers(domains)                         # one per domain, stored in checkpoints
    data = [n.apply(d) for n, d in zip(norms, domains)]      # the model trains on normalised states
    model = LatentPolicyModel([32, 37], [4, 4], num_tasks=9, cfg=cfg)
    align(model, data, cfg)                                  # proxy tasks, all domains
    adapt(model, norms[0].apply(source_target_task), cfg)    # target task, source domain only
    save_checkpoint("run/model.pt", model, cfg, norms, meta={"robots": ["Sawyer", "UR5e"]})
    load_checkpoint("run/model.pt").act(state, domain=1, task=target)   # zero-shot on domain 1
"""

from xrobot.align.bench import matmul_gflops, measure_throughput, training_flops_per_sample
from xrobot.align.checkpoint import (ALIGNED_FILE, FORMAT_VERSION, LoadedPolicy, load_checkpoint,
                                     check_alignment, read_alignment_meta, resumable_alignment,
                                     resumed_alignment_record, reused_alignment_record, save_alignment,
                                     save_checkpoint)
from xrobot.align.config import AlignConfig
from xrobot.align.data import DomainData, Normalizer, fit_normalizers
from xrobot.align.models import LatentPolicyModel
from xrobot.align.runtime import resolve_device, seed_everything
from xrobot.align.state import ALIGN_STATE_FILE, alignment_phase, read_align_state, saved_align_epochs
from xrobot.align.train import adapt, align

__all__ = [
    "AlignConfig",
    "DomainData",
    "Normalizer",
    "fit_normalizers",
    "LatentPolicyModel",
    "align",
    "adapt",
    "save_checkpoint",
    "load_checkpoint",
    "LoadedPolicy",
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
    "resolve_device",
    "seed_everything",
    "matmul_gflops",
    "measure_throughput",
    "training_flops_per_sample",
]
