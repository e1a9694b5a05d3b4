# Paper, Section V-B: 5000 s of exploration, transfer at 900 s; evaluated every 60 s like V-A.
duration: 5000.0
eval_every: 60.0
transfer_at: 900.0
