# The single-NAVCAM fly-by (flyby_navcam.yaml) flown from a SPICE SPK instead of the
# generated line: builders/build_demo_sources.py wrote the demo fly-by as an SPK type-13
# segment and a leap-seconds kernel; the harness samples it every second over the span
# through spiceypy and interpolates (cubic Hermite).
name: flyby_spk
seed: 1
scene: ../scenes/close.yaml
mode: sil-lockstep
trajectory:
  kind: spk
  file: ../trajectories/demo_flyby_70kms.bsp
  lsk: ../trajectories/leapseconds.tls  # UTC → ET through SPICE's str2et
  target: -1000  # the spacecraft's NAIF id in the kernel
  observer: 1000012  # 67P/Churyumov-Gerasimenko
  epoch_utc: "2030-01-01T00:00:00"  # loop time 0 (closest approach in this kernel)
  frame: J2000
  step_s: 1.0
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
