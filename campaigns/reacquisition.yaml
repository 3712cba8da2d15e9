# Dust-impact kicks of growing angular impulse at three times around closest approach:
# does the loop reacquire the nucleus, and how long does it take?
name: reacquisition
description: Kick magnitude × kick time → reacquisition time and success rate.
scenario: scenarios/reacquisition.yaml
mode: sil
vary:
  grid:
    dust.kicks[0].dL_Nms: [[0.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 3.0, 0.0], [0.0, 8.0, 0.0]]
    dust.kicks[0].t_s: [-20.0, 0.0, 20.0]
monte_carlo: {seeds: 5, base_seed: 2000}
metrics: [reacquisition_time_s, reacquired, lock_fraction]
plots:
  - {metric: reacquisition_time_s, x: "dust.kicks[0].dL_Nms", group: "dust.kicks[0].t_s"}
  - {metric: reacquired, x: "dust.kicks[0].dL_Nms", group: "dust.kicks[0].t_s"}
thresholds:
  - {metric: reacquired, stat: mean, ge: 0.8}
