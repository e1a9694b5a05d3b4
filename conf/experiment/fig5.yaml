# @package _global_
# Paper Fig. 5: three-link robots, LPA transfer at 900 s keeping only points whose error against
# the ground truth is at most a threshold (none, 0.001 ... 0.05 m), and scratch; 10 seeds, 5000 s.
defaults:
  - override /robot: three_link
  - override /schedule: three_link

experiment: fig5
conditions:
  scratch: {transfer: {method: none}}
  lpa@900: {transfer: {method: lpa}, schedule: {transfer_at: 900}}
  lpa@900_thr0.001: {transfer: {method: lpa, threshold: 0.001}, schedule: {transfer_at: 900}}
  lpa@900_thr0.005: {transfer: {method: lpa, threshold: 0.005}, schedule: {transfer_at: 900}}
  lpa@900_thr0.01: {transfer: {method: lpa, threshold: 0.01}, schedule: {transfer_at: 900}}
  lpa@900_thr0.02: {transfer: {method: lpa, threshold: 0.02}, schedule: {transfer_at: 900}}
  lpa@900_thr0.05: {transfer: {method: lpa, threshold: 0.05}, schedule: {transfer_at: 900}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,lpa@900,lpa@900_thr0.001,lpa@900_thr0.005,lpa@900_thr0.01,lpa@900_thr0.02,lpa@900_thr0.05
