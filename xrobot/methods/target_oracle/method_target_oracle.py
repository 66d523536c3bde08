"""``--method target-oracle``: the ceiling of a transfer table's row.

The same model, options and budget as ``ours-s`` (encoder, common latent policy, decoder), with the
one thing a zero-shot transfer never has: the target domain's own demos of the target task. They
join the target domain's proxy tasks in the alignment's behavioural cloning, and the common policy
adapts on them instead of on the source's. Evaluated on the target domain as every run is, it
answers whether this architecture, at this data size and budget, can do the target task on the
target robot at all; what a transfer method reaches is read against it.
"""

from __future__ import annotations

from typing import Any

from xrobot.core.data import DomainData
from xrobot.errors import XRobotError
from xrobot.methods.latent.method_latent import LatentMethod
from xrobot.methods.registry import register_method

__all__ = ["TargetOracleMethod", "ORACLE_ARCHITECTURE"]

#: The latent method whose model the oracle trains (the architecture of the tables' default rows).
ORACLE_ARCHITECTURE = "ours-s"


class TargetOracleMethod(LatentMethod):
    """``ours-s`` trained and adapted with the target domain's target-task demos."""

    names = ("target-oracle",)
    objective_of = ORACLE_ARCHITECTURE
    run_options = frozenset()  # its alignment holds the target task: never reused by a transfer
    reads_target_demos = True

    def training_config(self, cfg: Any, domain: Any, **overrides: Any):
        if not getattr(domain, "offers_target_demos", False):
            raise XRobotError(f"--method {cfg.method} trains on the target domain's target-task demos, which "
                              f"this domain ({type(domain).__name__}) does not load")
        return super().training_config(cfg, domain, **{"method": ORACLE_ARCHITECTURE, **overrides})

    def alignment_data(self, data) -> list:
        return [data.src_proxy, DomainData.concatenate([data.tgt_proxy, data.tgt_target])]

    def adaptation_data(self, data):
        return data.tgt_target


register_method(TargetOracleMethod())
