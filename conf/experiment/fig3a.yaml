# @package _global_
# Paper Fig. 3a: two-link robots, PA transfer at 60, 120, 180, 240 s and scratch; 10 seeds, 1000 s.
defaults:
  - override /robot: two_link
  - override /schedule: two_link

experiment: fig3a
conditions:
  scratch: {transfer: {method: none}}
  pa@60: {transfer: {method: pa}, schedule: {transfer_at: 60}}
  pa@120: {transfer: {method: pa}, schedule: {transfer_at: 120}}
  pa@180: {transfer: {method: pa}, schedule: {transfer_at: 180}}
  pa@240: {transfer: {method: pa}, schedule: {transfer_at: 240}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,pa@60,pa@120,pa@180,pa@240
