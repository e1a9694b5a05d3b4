# @package _global_
# Beyond the paper (issue 7): remedies for negative transfer that need no ground truth.
# Three-link robots, LPA transfer at 900 s, 5000 s, 10 seeds, in the regime where kt sees negative
# transfer: source experience uniform over the source's joint limits (about half of it lands
# within 1 cm; see fig4_uniform). `lpa@900 thr=0.005` is the paper's ground-truth oracle (Fig. 5).
# Remedies (labels):
#   density=Q  keep a source point only if the LPA mixture, fitted on the correspondences' commands,
#              finds it at least as typical (log-density) as the Q-quantile of the correspondences
#              themselves; Q=0: as typical as the least typical correspondence (no free parameter).
#   w=W        transferred samples weigh W in the nearest-neighbour average (own samples weigh 1);
#   tau=T      ... and that weight decays as exp(-t/T), t seconds since the transfer.
#   forget=R   a transferred sample is retired once one of the target's own commands lands within R
#              (fraction of each joint's range) of its command: own experience replaces it.
#   mlp        from the transfer on, a parametric inverse model (a 64x64 tanh MLP) warm-started on
#              all data (own and transferred) and updated online on own samples only. Not in the
#              default sweep (about 6 s a run, and it reaches under 1 % of the test points):
#              kt-run -m experiment=negative_transfer condition=mlp 'seed=range(10)'
defaults:
  - override /robot: three_link
  - override /schedule: three_link

experiment: negative_transfer
transfer:
  source_data: uniform
conditions:
  scratch: {transfer: {method: none}}
  lpa@900: {transfer: {method: lpa}, schedule: {transfer_at: 900}}
  oracle: {transfer: {method: lpa, threshold: 0.005}, schedule: {transfer_at: 900}}
  density0: {transfer: {method: lpa, filter: density, filter_quantile: 0.0}, schedule: {transfer_at: 900}}
  density0.01: {transfer: {method: lpa, filter: density, filter_quantile: 0.01}, schedule: {transfer_at: 900}}
  density0.05: {transfer: {method: lpa, filter: density, filter_quantile: 0.05}, schedule: {transfer_at: 900}}
  weight0.3: {transfer: {method: lpa, weight: 0.3}, schedule: {transfer_at: 900}}
  decay600: {transfer: {method: lpa, weight: 1.0, weight_decay: 600}, schedule: {transfer_at: 900}}
  forget0.05: {transfer: {method: lpa, forget_radius: 0.05}, schedule: {transfer_at: 900}}
  density0_forget0.05: {transfer: {method: lpa, filter: density, filter_quantile: 0.0, forget_radius: 0.05}, schedule: {transfer_at: 900}}
  mlp: {transfer: {method: lpa, inverse_model: mlp}, schedule: {transfer_at: 900}}
hydra:
  sweeper:
    params:
      seed: range(10)
      condition: scratch,lpa@900,oracle,density0,density0.01,density0.05,weight0.3,decay600,forget0.05,density0_forget0.05
