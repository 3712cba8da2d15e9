# Service settings for docker/compose.yaml (COMET_HIL_CONFIG). The executors and the Ray
# address are the server's: a campaign picks one by name (`executor: {name: ray}`).
executors:
  local: {kind: local, max_workers: 4}
  ray: {kind: ray, address: "ray://ray-head:10001", connect_timeout_s: 10}
default_executor: local
max_size_px: 2048
default_run_timeout_s: 3600
max_run_timeout_s: 21600
max_runs_per_campaign: 10000
