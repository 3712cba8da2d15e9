# The seed paper's cases: dust activity D0/D50/D100/D150 (activity scale 0, 0.5, 1, 1.5)
# and J10 (D100 with jets of strength 10). Per case: the CoB angular errors alpha/beta (mean,
# sigma, close-range), the shutter response and the error PSD (Welch), overlaid per case.
name: activity-sweep
description: >
  Angular error of the measured centre of brightness against the true nucleus centre, and its
  noise, as dust activity grows (D0 to D150) and with jets (J10).
scenario: scenarios/campaign_flyby.yaml
mode: sil
vary:
  cases:
    - {label: D0, overrides: {comet.activity: 0.0, comet.jets.strength: 0}}
    - {label: D50, overrides: {comet.activity: 0.5, comet.jets.strength: 0}}
    - {label: D100, overrides: {comet.activity: 1.0, comet.jets.strength: 0}}
    - {label: D150, overrides: {comet.activity: 1.5, comet.jets.strength: 0}}
    - {label: J10, overrides: {comet.activity: 1.0, comet.jets.strength: 10}}
monte_carlo: {seeds: 3, base_seed: 100}
metrics:
  - cob_error_alpha_mean_urad
  - cob_error_beta_mean_urad
  - cob_error_alpha_std_urad
  - cob_error_beta_std_urad
  - cob_error_close_urad
  - shutter_exposure_close_ms
  - cob_error_psd_peak_urad2_hz
plots:
  - {metric: cob_error_close_urad, x: case}
  - {metric: cob_error_alpha_std_urad, x: case}
  - {metric: cob_error_beta_std_urad, x: case}
  - {metric: shutter_exposure_close_ms, x: case}
  - {metric: cob_error_psd_peak_urad2_hz, x: case}
