# @package _global_
# Fig. 4b with the source experience drawn uniformly over the source's joint limits instead of
# around the correspondences (transfer.source_data=uniform): the LPA map then extrapolates far
# from its correspondences (about half the points land within 1 cm), the regime in which kt sees
# the paper's negative transfer.
defaults:
  - override /robot: three_link
  - override /schedule: three_link

experiment: fig4_uniform
transfer:
  source_data: uniform
conditions:
  scratch: {transfer: {method: none}}
  lpa@900: {transfer: {method: lpa}, schedule: {transfer_at: 900}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,lpa@900
