# kt's submitit_local launcher: `kt-run -m ... hydra/launcher=submitit_local` runs each job of the
# sweep as its own Python process through submitit, on this machine. It is the same code path as
# submitit_slurm (pickled job, submitit folder, results collected by the main process), so it is
# the way to try a cluster sweep locally; CI runs a small sweep on it (tests/test_sweep.py).
#
# Caveats: submitit's local executor starts EVERY job at once (no array_parallelism): a large
# sweep oversubscribes a small machine -- use hydra/launcher=joblib for local parallel work.
# Each job's stdout/stderr (its log, its progress) goes to ${hydra.sweep.dir}/.submitit/<pid>/;
# the sweep-level "sweep: k/N jobs done" lines are printed by the main process.
#
# Overrides: hydra.launcher.timeout_min=30 (a job is killed after it), hydra.launcher.mem_gb=...
#
# This file shadows the structured config of the same name that hydra-submitit-launcher 1.2.0
# registers (see conf/hydra/launcher/joblib.yaml for why it repeats every key).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
# maximum time for one job in minutes (a full 1000 s paper run takes a few seconds)
timeout_min: 60
cpus_per_task: 1
gpus_per_node: null
tasks_per_node: 1
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
