# The smallest useful campaign: the shipped SIL fly-by at three dust activities, two seeds.
# Run it with `comet-hil campaign campaigns/demo.yaml` (or POST it to `comet-hil serve`).
name: demo
description: SIL fly-by at 70 km/s, 1000 km miss, three dust activities, two seeds each.
scenario: scenarios/campaign_flyby.yaml
mode: sil
vary:
  grid:
    comet.activity: [0.0, 1.0, 1.5]
monte_carlo: {seeds: 2, base_seed: 1}
metrics: [cob_error_rms_urad, cob_error_close_urad, lock_fraction]
plots:
  - {metric: cob_error_close_urad, x: comet.activity}
thresholds:
  - {metric: lock_fraction, stat: min, ge: 0.5}
