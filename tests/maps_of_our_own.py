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


class NeedsScale:
    """Its one parameter has no default."""

    def __init__(self, scale):
        self.scale = scale

    def fit(self, z_source, z_target):
        return self

    def transform(self, z):
        return np.asarray(z) * self.scale


class ForgetsToReturnSelf(Shift):
    def fit(self, z_source, z_target):
        super().fit(z_source, z_target)


class WrongShape(Shift):
    def transform(self, z):
        return np.asarray(z)[:, :2]


class GivesNaN(Shift):
    def transform(self, z):
        out = super().transform(z)
        out[0, 0] = np.nan
        return out


class PerJoint(ProcrustesAnalysis):
    """Needs the number of joints (no default) and one gain per joint; checks both."""

    def __init__(self, motor_dims, gains=None):
        if gains is not None and len(gains) != motor_dims:
            raise ValueError(f"gains needs one value per joint ({motor_dims})")
        super().__init__()
        self.motor_dims, self.gains = motor_dims, gains

    def fit(self, z_source, z_target):
        if z_source.shape[1] != self.motor_dims + 2:
            raise ValueError(f"rows of {z_source.shape[1]} columns for {self.motor_dims} joints")
        return super().fit(z_source, z_target)


class FailsToFit(Shift):
    def fit(self, z_source, z_target):
        raise RuntimeError("singular matrix")


class FailsToTransform(Shift):
    def transform(self, z):
        raise ValueError("no such rows")


class DensityNaN(WrappedLPA):
    def log_density(self, z):
        return np.full(len(z), np.nan)


class DensityScalar(WrappedLPA):
    def log_density(self, z):
        return 0.0
