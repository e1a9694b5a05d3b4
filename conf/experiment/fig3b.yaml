# @package _global_
# Paper Fig. 3b: two-link robots, LPA transfer at 60, 120, 180, 240 s and scratch; 10 seeds, 1000 s.
defaults:
  - override /robot: two_link
  - override /schedule: two_link

experiment: fig3b
conditions:
  scratch: {transfer: {method: none}}
  lpa@60: {transfer: {method: lpa}, schedule: {transfer_at: 60}}
  lpa@120: {transfer: {method: lpa}, schedule: {transfer_at: 120}}
  lpa@180: {transfer: {method: lpa}, schedule: {transfer_at: 180}}
  lpa@240: {transfer: {method: lpa}, schedule: {transfer_at: 240}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,lpa@60,lpa@120,lpa@180,lpa@240
