# The demo (`make demo`): a closed-loop 70 km/s, 1000 km fly-by of a 67P-like nucleus, from
# 10⁴ km to 10³ km past closest approach, with sampled dust impacts and three cameras, each in
# its own stimulator with its own display and simulated DPU on its own pty serial link: the
# NAVCAM (5°, 512², 10 Hz) that the pointing loop follows, a co-aligned wide-angle camera (30°,
# 256², 10 Hz, more latency) that takes over the pointing if the NAVCAM is lost, and a star
# tracker (20°, f/1.2, 512², 4 Hz) whose attitude the LOS of the other two is referred to; the
# navigation filter fuses all three. Rendered by the GL renderer. The star tracker looks 30°
# from +y_B (the guidance roll puts +y_B on the orbit normal, 90° from the Sun) towards −z_B,
# away from the nucleus: the coma's column is smaller there, and a star in a 141″ pixel must
# outshine it. The loop ticks at 20 Hz (gcd of 100 ms and 250 ms). The single-NAVCAM variant
# is flyby_navcam.yaml.
name: flyby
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
cameras:
  - name: navcam
    role: navcam
    rate_hz: 10.0
    aperture: {centre_B_m: [-1.0, 0.3, 0.2], radius_m: 0.04}
  - name: wac
    role: wide
    fov_deg: 30.0
    size_px: 256
    rate_hz: 10.0
    dpu: {link: serial, latency_ms: 80.0, centroid_sigma_px: 1.5, onboard_mag_limit: 5.0}
    aperture: {centre_B_m: [-1.0, -0.3, 0.2], radius_m: 0.03}
  - name: startracker
    role: star_tracker
    # a 20° f/1.2 tracker rendered at 512² (141″ pixels): 0.1 px centroids on its V ≤ 6.5
    # stars give ≈ 20″ in the closed loop at CA − 30 s (the roll about its boresight
    # dominates, Liebe 2002; 256² at 14.8° gave 50-90″); the onboard catalogue is
    # aberration-corrected; a low ADC gain keeps its exposures short enough for 4 Hz
    intrinsics: {focal_length_mm: 50.0, f_number: 1.2}
    fov_deg: 20.0
    size_px: 512
    camera: {gain_e_per_dn: 2.0}
    rate_hz: 4.0
    boresight_B: [0.0, 0.866, -0.5]
    dpu: {link: serial, latency_ms: 100.0, onboard_mag_limit: 6.5}
