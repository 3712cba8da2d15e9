# Reacquisition after a scripted dust kick: the campaign (campaigns/reacquisition.yaml) varies
# the kick's angular impulse, axis and time around closest approach and pairs each run with a
# control run without the kick. Without a kick this scenario is the undisturbed-tracking case
# of the README (agile preset, PD with the filter's rate and acceleration feed-forward).
name: reacquisition
seed: 2000
scene: ../scenes/close.yaml
mode: sil-lockstep
trajectory: {kind: flyby, v_rel_km_s: 70.0, miss_km: 1000.0, t_ca_s: 0.0}
time: {t_start_s: -30.0, t_end_s: 60.0, camera_rate_hz: 5.0}
render: {backend: gl, size_px: 128}
display: {bit_depth: 10, dither: temporal}
dpu: {link: inprocess, latency_ms: 50.0}
gnc: {controller: pd, spacecraft: agile}
dust:
  sampled: false
  kicks:
    - {t_s: -20.0, dL_Nms: [0.0, 0.3, 0.0]}
