# kt on ray: `pip install "kt[ray]"` (hydra-ray-launcher; it brings ray, ~1 GB), then
#   kt-run -m experiment=fig3b hydra/launcher=ray
# starts a local ray instance and runs the jobs as ray tasks, one core each. To use a running
# ray cluster: hydra.launcher.ray.init.address=auto (or ray://HOST:10001); the sweep directory
# must then be on a file system every node shares.
#   hydra.launcher.ray.init.num_cpus=4     cores of the local ray instance (null = all)
#   hydra.launcher.ray.remote.num_cpus=1   cores reserved per job (a kt job is single-threaded)
# Ray writes session files under the temp folder (/tmp/ray) and ~/.cache.
# Without hydra-ray-launcher installed, kt-run says so in one line and exits 2 (kt/cli.py).
#
# This file shadows the structured config of the same name that hydra-ray-launcher 1.2 registers
# (see conf/hydra/launcher/joblib.yaml for why it repeats every key).
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
    num_cpus: null
    include_dashboard: false
  remote:
    num_cpus: 1
