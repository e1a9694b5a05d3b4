"""Domain maps of one's own, as a researcher would write them (transfer.map_class), for the tests."""

from __future__ import annotations

import numpy as np

from kt.transfer import LocalProcrustesAnalysis, ProcrustesAnalysis


class WrappedPA(ProcrustesAnalysis):
    """kt's Procrustes map under another name: a run with it must equal transfer=pa's."""


class Shift:
    """Moves the source data by the mean difference of the correspondences, times ``scale``."""

    def __init__(self, scale: float = 1.0):
        self.scale = scale

    def fit(self, z_source, z_target):
        self.shift_ = self.scale * (np.mean(z_target, axis=0) - np.mean(z_source, axis=0))
        return self

    def transform(self, z):
        return np.asarray(z) + self.shift_


class WrappedLPA(LocalProcrustesAnalysis):
    """Has log_density: the density filter may use it."""


NOT_A_CLASS = 3
