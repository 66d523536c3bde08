"""Shared-feature BC, a calibration baseline of the robot domain: behavioural cloning on the features
both robots measure alike (the grip site's world position and the gripper's opening), run on the
target robot with no alignment. Its configuration, model, training and checkpoint are
``modeling_shared_features``; its registration ``method_shared_features``."""

from xrobot.methods.shared_features.modeling_shared_features import (SHARED_FEATURES_KIND, LoadedSharedFeatures,
                                                                     SharedFeatureConfig, SharedFeatureModel,
                                                                     load_shared_features, save_shared_features,
                                                                     train_shared_features)

__all__ = ["SharedFeatureConfig", "SharedFeatureModel", "LoadedSharedFeatures", "SHARED_FEATURES_KIND",
           "train_shared_features", "save_shared_features", "load_shared_features"]
