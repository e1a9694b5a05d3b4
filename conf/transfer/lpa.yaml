# Local Procrustes Analysis (Makondo et al. 2015): a GMM on the source motor space, one PA per
# cluster, outputs blended by the responsibilities.
method: lpa
threshold: null
# Source samples to transfer; null = as many as a scratch run of this schedule collects
# (duration x rate): the experienced robot has explored as long as the new one will, so a
# shorter schedule.duration also transfers less (set a number to keep it fixed).
n_source: null
source_data: correspondence
# Split a cluster while its own correspondence RMSE exceeds c_min (z units: rad and m).
# 1 mm is the Humanoids 2015 value.
c_min: 0.001
# Smallest cluster a split may leave; null = D + 1 (D = d + m), the least for a full-rank PA.
n_min: null
# A cap on the clusters (METHOD.md has none): the three-link transfer at 900 s ends at or near it
# (K = 49 on average, `python scripts/coverage.py`); raise it to let the splitting run on.
max_components: 50
# Restarts of the splitting initialisation; the best GMM likelihood is kept.
n_restarts: 3
reg_covar: 1.0e-6
