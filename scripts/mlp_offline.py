"""How precise can the parametric inverse model be at best? Offline, on uniform data.

Trains kt's MLPInverse (transfer.inverse_model=mlp) on 5000 commands drawn uniformly within each
target arm's joint limits, for 5 and 50 epochs, and prints the reaching rate within 1 cm and the
mean error on 2000 fresh uniform positions.

    python scripts/mlp_offline.py
"""

from __future__ import annotations

import argparse

import numpy as np

from kt.models import MLPInverse
from kt.robots import load_pair


def main() -> None:
    print("| robot | epochs | within 1 cm | mean error (m) |")
    print("|---|---|---|---|")
    for name in ("two_link", "three_link"):
        arm = load_pair(name).target
        rng = np.random.default_rng(0)
        q = arm.sample_joints(5000, rng)
        x = arm.forward(q)
        q_test = arm.sample_joints(2000, rng)
        x_test = arm.forward(q_test)
        for epochs in (5, 50):
            model = MLPInverse(arm.joint_limits, arm.reach).partial_fit(q, x, epochs=epochs, rng=rng)
            errors = np.linalg.norm(arm.forward(arm.clip(model.predict(x_test))) - x_test, axis=1)
            print(f"| {name} | {epochs} | {np.mean(errors <= 0.01):.1%} | {errors.mean():.3f} |")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()  # --help, no options
    main()
