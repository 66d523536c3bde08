"""The target oracle, a calibration row: the latent method's model trained on the target domain's
own target-task demos, which no transfer method may use; the ceiling of a transfer table's row.
Its registration and training are ``method_target_oracle``; its model, configuration and checkpoint
are the latent method's (:mod:`xrobot.methods.latent`)."""

from xrobot.methods.target_oracle.method_target_oracle import ORACLE_ARCHITECTURE, TargetOracleMethod

__all__ = ["TargetOracleMethod", "ORACLE_ARCHITECTURE"]
