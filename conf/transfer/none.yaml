# Learn from scratch: no transfer.
method: none
threshold: null
# No effect without a transfer. Written out because it is part of every run's config hash: the
# schema's default is correspondence now, and scratch jobs of existing sweep folders were hashed
# with uniform (kt-run would refuse to resume them as "another configuration").
source_data: uniform
