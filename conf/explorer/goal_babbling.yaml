# Random goal babbling with an incremental weighted nearest-neighbour inverse model.
# Values the paper leaves open; the README's sensitivity table (scripts/sensitivity.py) measures them.
name: goal_babbling
# Neighbours averaged by the inverse model: 3, the common choice in the goal-babbling literature.
k: 3
# Inverse-distance weights (scikit-learn's weights="distance"): the nearest sample dominates.
weights: distance
# Gaussian exploratory noise, standard deviation as a fraction of each joint's range.
noise: 0.05
# Goals uniform in the bounding box of the target's reachable positions (explauto's sensory box).
goal_region: box
# Cell size of the `workspace` goal region, metres.
goal_cell: 0.02
# Samples per second of exploration: one command executed and observed per second.
rate: 1.0
# Random commands before goal babbling starts (an empty model cannot predict).
motor_babbling: 10
# An inverse model of one's own instead of k-NN (README, "An inverse model of your own"): the
# import path of its class (predict(x), partial_fit(q, x)); null is kt's nearest-neighbour model.
model_class: null
# Its keyword arguments (++explorer.model_params.NAME=VALUE on the command line).
model_params: {}
# Goals it predicts before it learns from their samples (1: it learns every sample as it comes).
model_batch: 1
