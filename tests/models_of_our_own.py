"""Inverse models of one's own, as a researcher would write them (explorer.model_class), for the
tests."""

from __future__ import annotations

import numpy as np

from kt.models import NearestNeighbourInverse


class WrappedKNN:
    """kt's nearest-neighbour model behind the plain interface: a run with it must give the
    default run's rows."""

    def __init__(self, k: int = 3, weights: str = "distance"):
        self.inner = NearestNeighbourInverse(k=k, weights=weights)

    def partial_fit(self, q, x, group=0):
        self.inner.partial_fit(q, x, group=group)
        return self

    def predict(self, x):
        return self.inner.predict(x)


class Affine:
    """Least squares q = [x, 1] W over every sample so far (a poor inverse model of an arm)."""

    def __init__(self, joint_limits, ridge: float = 1e-9):
        self.d, self.ridge = len(joint_limits), ridge
        self.xtx, self.xtq = None, None

    def partial_fit(self, q, x):
        a = np.hstack([x, np.ones((len(x), 1))])
        self.xtx = a.T @ a if self.xtx is None else self.xtx + a.T @ a
        self.xtq = a.T @ q if self.xtq is None else self.xtq + a.T @ q
        return self

    def predict(self, x):
        w = np.linalg.solve(self.xtx + self.ridge * np.eye(len(self.xtx)), self.xtq)
        return np.hstack([x, np.ones((len(x), 1))]) @ w


class Seeded:
    """Predicts a random command within the limits, from its random_state: a run's seed decides it."""

    def __init__(self, joint_limits, random_state):
        self.limits = np.asarray(joint_limits)
        self.rng = np.random.default_rng(random_state)
        self.random_state = random_state

    def partial_fit(self, q, x):
        return self

    def predict(self, x):
        low, high = self.limits[:, 0], self.limits[:, 1]
        return low + self.rng.random((len(x), len(low))) * (high - low)


class WrongShape(Affine):
    def predict(self, x):
        return super().predict(x)[:, :1]


class Fails(Affine):
    def partial_fit(self, q, x):
        raise ValueError("no room for these samples")


class NeedsWidth:
    def __init__(self, width):
        self.width = width

    def partial_fit(self, q, x):
        return self

    def predict(self, x):
        return np.zeros((len(x), 2))


NOT_A_CLASS = 3


class Words(Affine):
    def predict(self, x):
        return [["up", "down"]] * len(x)


class GlobalNoise(Affine):
    """Draws from numpy's global generator, not from a random_state."""

    def predict(self, x):
        return super().predict(x) + np.random.normal(0.0, 0.01, (len(x), self.d))


class GlobalInit(Affine):
    """Draws its starting weights from numpy's global generator in its constructor."""

    def __init__(self, joint_limits):
        super().__init__(joint_limits)
        self.jitter = np.random.standard_normal()


class Appends(Affine):
    """Changes the list it is given."""

    def __init__(self, joint_limits, widths=(1,)):
        super().__init__(joint_limits)
        widths.append(len(widths))


class Outer:
    class Nested(Affine):
        pass
