# Procrustes Analysis (Bocsi et al. 2013): one global affine map of z = [q; x].
method: pa
# Metres; keep only transferred points whose error against the target's true kinematics is
# at most it (the paper's ground-truth analysis, Fig. 5). null keeps all.
threshold: null
# Source samples to transfer; null = as many as a scratch run of this schedule collects
# (duration x rate): the experienced robot has explored as long as the new one will, so a
# shorter schedule.duration also transfers less (set a number to keep it fixed).
n_source: null
# Where the source's experience lies: correspondence (around the commands the target explored,
# where the map was learned), uniform (over the source's joint limits) or babbling (the
# source's own goal babbling); README, Choices the paper leaves open.
source_data: correspondence
