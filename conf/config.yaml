# kt-run: one run by default (two-link robots, LPA transfer at 180 s, seed 0).
# Sweeps: kt-run -m 'seed=range(10)' transfer=pa,lpa ; presets: kt-run -m experiment=fig3b
defaults:
  - kt_schema
  - robot: two_link
  - explorer: goal_babbling
  - transfer: lpa
  - schedule: two_link
  - _self_
  - experiment: null

seed: 0
# The curve's name in results.csv; null derives it (scratch, lpa@180, lpa@900 thr=0.005).
label: null
# The preset that produced a run (a results.csv column); presets set it.
experiment: custom
# A preset's named condition (see its `conditions` table); null runs the groups as composed.
condition: null
conditions: {}

evaluation:
  # Test points: one per 2 cm cell of the reachable task space (two-link target: 2206 points, three-link: 7369).
  spacing: 0.02
  # Reached means within 1 cm (the paper's threshold).
  tolerance: 0.01

hydra:
  # Sweep progress lines ("sweep: 12/40 jobs done, 35 s elapsed, ~82 s left") under every launcher.
  callbacks:
    sweep_progress:
      _target_: kt.sweep.SweepProgress
  job:
    name: kt-run
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [experiment, hydra.launcher.n_jobs, hydra.sweep.dir, hydra.run.dir]
  # kt-run writes the job's record (.hydra/) itself, with its results (kt/cli.py _save_record):
  # Hydra's write at the job's start would overwrite the record of results a refused job leaves.
  output_subdir: null
  run:
    # Not outputs/runs: make reproduce keeps its sweeps there and make plot reads all of it.
    # To the microsecond: runs a script starts together get folders of their own.
    dir: outputs/single/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: outputs/sweeps/${experiment}
    subdir: ${hydra:job.override_dirname}
  help:
    app_name: kt-run
    header: |
      kt-run: goal babbling with inter-robot knowledge transfer (Makondo & Rosman 2019).
      One run writes results.csv into its run directory; -m runs a sweep.
    footer: |
      Examples:
        kt-run                                  # two-link, LPA transfer at 180 s, seed 0
        kt-run transfer=none schedule.duration=500
        kt-run -m 'seed=range(10)' transfer=pa,lpa
        kt-run -m experiment=fig3b hydra/launcher=joblib
      Then: kt-plot outputs/sweeps --out outputs
