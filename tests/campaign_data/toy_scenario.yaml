# A cheap, real scenario for the campaign tests: a 32×32 coma image around the nucleus.
comet:
  afrho_cm: 1000.0
  activity: 1.0
  radius_km: 2.0
camera:
  size_px: 32
  range_km: 1000.0
noise:
  rel_sigma: 0.01
knobs:
  sleep_s: 0.0
  crash: never      # never | once (first attempt dies) | always
  fail: false       # raise inside the run
  log_path: null    # append "run_index" to this file when a run finishes
  child: false      # start a child process (a stand-in for a run's DPU process)
