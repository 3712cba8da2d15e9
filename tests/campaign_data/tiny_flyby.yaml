# A real closed-loop scenario small enough for the results-page tests: the campaign fly-by
# (harness/orchestrator) for 4 s around closest approach at 64², DPU in-process (~1 s a run).
name: tiny_flyby
seed: 1
scene: ../../campaigns/scenes/close.yaml
mode: sil-lockstep
trajectory: {kind: flyby, v_rel_km_s: 70.0, miss_km: 1000.0, t_ca_s: 0.0}
time: {t_start_s: -3.0, t_end_s: 1.0, camera_rate_hz: 10.0}
render: {backend: gl, size_px: 64}
display: {bit_depth: 10, dither: temporal}
dpu: {link: inprocess, latency_ms: 50.0}
gnc: {controller: pd, spacecraft: agile}
dust: {sampled: true}
