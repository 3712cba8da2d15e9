# Nightly simulated-DPU regression: the closed loop against the simulated DPU process over the
# pty serial link and over the CAN path, checked against thresholds and the stored baseline.
# `comet-hil campaign campaigns/nightly.yaml` exits non-zero on a regression;
# `--update-baseline` rewrites baselines/nightly.json from a trusted run; `.ci/run` runs a
# shortened version (`--seeds 1`).
name: nightly
description: Closed loop with the simulated DPU over serial (pty) and CAN.
scenario: scenarios/nightly_sim_dpu.yaml
mode: sil
executor: {kind: local, workers: 2, max_retries: 1, run_timeout_s: 1800}
vary:
  grid:
    dpu.link: [serial, can]
monte_carlo: {seeds: 3, base_seed: 4242}
metrics: [cob_error_rms_urad, cob_error_close_urad, lock_fraction, packets_lost]
# Thresholds: the measured centre of brightness must stay on the nucleus through closest
# approach (the 67P-like nucleus's angular radius at 1000 km is 1620 µrad, the seed paper's
# criterion); the stored baseline catches smaller regressions.
thresholds:
  - {metric: cob_error_close_urad, stat: max, le: 1620.0}
  - {metric: cob_error_rms_urad, stat: mean, le: 1000.0}
  - {metric: lock_fraction, stat: min, ge: 0.9}
  - {metric: packets_lost, stat: max, le: 0.0}
baseline: {path: baselines/nightly.json, rel_tol: 0.15, abs_tol: 1.0}
