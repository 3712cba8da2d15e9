# The single-NAVCAM fly-by (flyby_navcam.yaml) with its attitude replayed from a CCSDS
# AEM (nucleus pointing every 0.1 s, builders/build_demo_sources.py) instead of the
# closed loop: the cameras and DPUs see the file's attitude; guidance and control still
# run and are logged, but do not move the spacecraft, and dust kicks are not applied.
name: flyby_aem
seed: 1
scene: ../scenes/close.yaml
mode: sil-lockstep
trajectory:
  kind: flyby
  v_rel_km_s: 70.0
  miss_km: 1000.0
  t_ca_s: 0.0
  v_hat_N: [1.0, 0.0, 0.0]
  b_hat_N: [0.0, 1.0, 0.0]
attitude:
  kind: aem
  file: ../trajectories/demo_nucleus_pointing.aem
  epoch_utc: "2030-01-01T00:00:00"  # loop time 0
time:
  t_start_s: -142.5
  t_end_s: 14.3
  camera_rate_hz: 10.0
render:
  backend: gl
  size_px: 512
display:
  bit_depth: 10
  dither: temporal
dpu:
  link: serial
  latency_ms: 50.0
gnc:
  controller: pd
  spacecraft: agile
dust:
  sampled: true
  beta: 1.0
