# kt's joblib launcher: `kt-run -m ... hydra/launcher=joblib` runs the sweep's jobs in parallel on
# this machine (loky worker processes, reused across jobs; every job seeds itself from its config,
# so results are identical to the basic launcher's).
#
#   n_jobs   how many jobs run at once. Default: $KT_JOBS if set, else -1 = one per core.
#            Override with `hydra.launcher.n_jobs=2` or `KT_JOBS=2 kt-run -m ...`
#            (`make reproduce JOBS=2` sets how many presets run at once, not this).
#
# Why a full copy instead of extending the plugin's config: this file shadows the structured
# config `hydra/launcher/joblib` that hydra-joblib-launcher registers (pkg://kt.conf comes before
# structured:// in the search path, see `kt-run --info searchpath`). With hydra-core 1.3.8 a file
# cannot extend a config of the same name (`defaults: [joblib]` recurses forever), and setting
# `hydra.launcher.n_jobs` in config.yaml would break the basic launcher. So the `_target_` and the
# plugin's defaults (hydra_plugins/hydra_joblib_launcher/config.py, v1.2.0) are repeated here.
# oc.decode turns the environment variable's string into an int.
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: ${oc.decode:${oc.env:KT_JOBS,-1}}
backend: null
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
