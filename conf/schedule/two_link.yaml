# Paper, Section V-A: 1000 s of exploration, evaluated every 60 s.
duration: 1000.0
eval_every: 60.0
# kt-run's default transfer time; Fig. 3 sweeps 60, 120, 180 and 240 s.
transfer_at: 180.0
