# Learn from scratch: no transfer.
method: none
threshold: null
