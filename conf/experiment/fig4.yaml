# @package _global_
# Paper Fig. 4b: three-link robots, LPA transfer at 900 s and scratch; 10 seeds, 5000 s.
defaults:
  - override /robot: three_link
  - override /schedule: three_link

experiment: fig4
conditions:
  scratch: {transfer: {method: none}}
  lpa@900: {transfer: {method: lpa}, schedule: {transfer_at: 900}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,lpa@900
