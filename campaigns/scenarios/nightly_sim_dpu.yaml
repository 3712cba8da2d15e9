# Nightly regression: the closed loop against the simulated DPU as its own process, over the
# pty serial link (the campaign also runs it over CAN), through closest approach.
name: nightly_sim_dpu
seed: 4242
scene: ../scenes/close.yaml
mode: sil-lockstep
trajectory: {kind: flyby, v_rel_km_s: 70.0, miss_km: 1000.0, t_ca_s: 0.0}
time: {t_start_s: -8.0, t_end_s: 2.0, camera_rate_hz: 10.0}
render: {backend: gl, size_px: 256}
display: {bit_depth: 10, dither: temporal}
dpu: {link: serial, latency_ms: 50.0}
gnc: {controller: pd, spacecraft: agile}
dust: {sampled: true}
