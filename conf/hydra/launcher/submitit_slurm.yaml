# kt on a SLURM cluster: `kt-run -m experiment=fig3b hydra/launcher=submitit_slurm
#   hydra.launcher.partition=NAME` submits the sweep as one SLURM job array through submitit and
# waits for it (run it inside tmux/screen on the login node, or resubmit later: finished jobs are
# skipped). The sweep directory must be on a file system the compute nodes share.
#
# The overrides you usually want (all under hydra.launcher.):
#   partition=NAME           SLURM partition (sbatch --partition); null = the cluster's default
#   timeout_min=60           wall time of ONE job in minutes (sbatch --time)
#   cpus_per_task=1          cores per job; a kt job is single-threaded (LPA pins BLAS to 1 thread)
#   mem_gb=2                 memory per job in GB (sbatch --mem)
#   array_parallelism=256    at most this many jobs of the array run at once (sbatch --array=...%N)
#   account=NAME, qos=NAME, constraint=..., exclude=...   as in sbatch
#   setup=["module load python/3.11", "source .venv/bin/activate"]   lines run before the job
#   additional_parameters={mail-user: me@example.org, mail-type: END}   any other sbatch option
# e.g. kt-run -m experiment=fig3b hydra/launcher=submitit_slurm hydra.launcher.partition=cpu \
#        hydra.launcher.timeout_min=20 hydra.launcher.array_parallelism=50
# Job logs: ${hydra.sweep.dir}/.submitit/<array id>_<task>/. The sweep-level progress lines are
# printed by the submitting process, which counts finished jobs in the sweep directory.
#
# This file shadows the structured config of the same name that hydra-submitit-launcher 1.2.0
# registers (see conf/hydra/launcher/joblib.yaml for why it repeats every key).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
gpus_per_node: null
tasks_per_node: 1
mem_gb: 2
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
# SIGUSR1 this many seconds before the time limit
signal_delay_s: 120
# resubmissions after a timeout; 0 because a kt job restarts from scratch anyway (it is short)
max_num_timeout: 0
additional_parameters: {}
array_parallelism: 256
setup: null
