# The single-NAVCAM variant of the demo fly-by, used by the single-camera benchmarks
# (benchmarks/closed_loop.py's 1024²/512² loop, chain_stages.py, effects.py): a closed-loop
# 70 km/s, 1000 km fly-by of a 67P-like nucleus, from 10⁴ km to 10³ km past closest approach,
# against the simulated DPU over a pty serial link, with sampled dust impacts. Rendered by the
# GL renderer at 512² (NAVCAM's 5° field). The demo itself (flyby.yaml) adds a wide-angle
# camera and a star tracker.
name: flyby_navcam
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
