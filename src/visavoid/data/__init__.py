"""Crash-safe episode datasets: `Recorder` writes them, `Dataset` reads them.

Importing this package imports h5py (`import visavoid` alone does not).
"""

from visavoid.data.dataset import Dataset, DatasetMeta, EpisodeInfo, EpisodeReader
from visavoid.data.recorder import EpisodeWriter, Recorder

__all__ = ["Dataset", "DatasetMeta", "EpisodeInfo", "EpisodeReader", "EpisodeWriter", "Recorder"]
