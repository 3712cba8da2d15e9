# Dust-impact kicks of growing angular impulse, about two axes, at three times around closest
# approach of the 70 km/s / 1000 km fly-by: does the loop keep or regain the nucleus, and how
# long until it points where it would have without the kick?
#
# Each run is paired with its control run (same scenario and seed, no kick) by the run
# function below; reacquisition_time_s is kick → nucleus-locked and within 0.05° of the
# control's attitude for 1 s (harness/campaigns/reacquisition.py).
#
# The kicks, with the agile spacecraft (I = diag(500, 450, 400) kg m², 2 N m / 40 N m s wheels):
#   about y_B (the axis the line of sight turns about: the boresight swings in the fly-by plane)
#     0.5 / 2 / 5 / 15 N m s → 0.064 / 0.25 / 0.64 / 1.91 °/s; torque-limited stopping angle
#     ω²/(2·τ/I) = 0.01 / 0.12 / 0.80 / 7.2° against the NAVCAM's 2.5° half-field: the 15 N m s
#     kick takes the nucleus out of the field, the smaller ones do not (measured peaks: 0.06 /
#     0.2 / 0.6–1.2°; a 10 N m s kick peaks at 2.3° at −20 s and stays in the field there).
#   about z_B (roll about the boresight): 0.072 / 0.29 / 0.72 / 2.15 °/s; the nucleus stays in
#     the field whatever the roll, so only the attitude has to come back.
#   A grain hitting the −x_B shield (the ram face at CA) gives ΔL = β m v ℓ about y or z, never
#   about x; with ℓ ≤ 0.77 m (the panel's half-height plus the CoM offset) and β = 1 at 70 km/s
#   the kicks are grains of 9 / 37 / 93 / 278 mg (1 mg: 0.054 N m s, 50 mg: 2.7 N m s).
name: reacquisition
description: Kick size × axis × time → lock lost, reacquisition time (vs control run), success rate.
scenario: scenarios/reacquisition.yaml
mode: sil
runner: harness.campaigns.reacquisition:run_kick_pair
vary:
  grid:
    dust.kicks[0].dL_Nms:
      - [0.0, 0.5, 0.0]
      - [0.0, 2.0, 0.0]
      - [0.0, 5.0, 0.0]
      - [0.0, 15.0, 0.0]
      - [0.0, 0.0, 0.5]
      - [0.0, 0.0, 2.0]
      - [0.0, 0.0, 5.0]
      - [0.0, 0.0, 15.0]
    dust.kicks[0].t_s: [-20.0, 0.0, 20.0]
monte_carlo: {seeds: 3, base_seed: 2000}
metrics:
  - lock_lost_s
  - reacquisition_time_s
  - peak_boresight_error_deg
  - peak_pointing_offset_deg
  - reacquired
  - kick_dL_Nms
  - kick_rate_deg_s
  - control_boresight_error_close_deg
  - lock_fraction
plots:
  - {metric: reacquisition_time_s, x: "dust.kicks[0].dL_Nms", group: "dust.kicks[0].t_s"}
  - {metric: lock_lost_s, x: "dust.kicks[0].dL_Nms", group: "dust.kicks[0].t_s"}
  - {metric: peak_boresight_error_deg, x: "dust.kicks[0].dL_Nms", group: "dust.kicks[0].t_s"}
thresholds:
  # the stated limit: reacquired = locked and within 0.05° of the control's attitude for 1 s,
  # within 30 s of the kick (harness/campaigns/reacquisition.py LIMIT_S). The 15 N m s kick
  # about y at CA (14° off) or at +20 s (10° off) comes back after 49 / 34 s — the PD's 0.5°/s
  # slew-rate cap — and fails that limit: 22 of the 24 kicks per seed are reacquired in time.
  - {metric: reacquired, stat: mean, ge: 0.9}
  - {metric: reacquisition_time_s, stat: median, le: 15.0}
  # most kicks must not cost the lock at all (a DPU or loop that drops it on small kicks fails)
  - {metric: lock_lost_s, stat: median, le: 1.0}
  # the control runs' undisturbed tracking near closest approach (a loop that lags fails)
  - {metric: control_boresight_error_close_deg, stat: max, le: 0.05}
