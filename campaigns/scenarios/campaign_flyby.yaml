# The fly-by at campaign scale: the demo's geometry and its NAVCAM's chain alone, 256² (5° field) and
# the last 30 s before closest approach to 10 s after, DPU in-process (same numbers as over
# the serial link, see tests/test_orchestrator.py) so that sweeps of many runs stay cheap.
name: campaign_flyby
seed: 1
scene: ../scenes/close.yaml
mode: sil-lockstep
trajectory: {kind: flyby, v_rel_km_s: 70.0, miss_km: 1000.0, t_ca_s: 0.0}
time: {t_start_s: -30.0, t_end_s: 10.0, camera_rate_hz: 10.0}
render: {backend: gl, size_px: 256}
display: {bit_depth: 10, dither: temporal}
dpu: {link: inprocess, latency_ms: 50.0}
gnc: {controller: pd, spacecraft: agile}
dust: {sampled: true}
