"""Demonstration data: HDF5 files in robomimic layout, flat arrays for training."""

from xrobot.data.dataset import DemoArrays, load_demo_arrays
from xrobot.data.hdf5 import DemoFile, DemoWriter, Episode, TaskStats

__all__ = ["DemoArrays", "DemoFile", "DemoWriter", "Episode", "TaskStats", "load_demo_arrays"]
