# Closest approach of a 1000 km fly-by: the nucleus spans ~50 px, the coma is bright
# around it and hides the faint stars.
name: close
pose:
  r_CN_N_km: [0.0, 1000.0, 0.0]
  look_at_N_km: [0.0, 0.0, 0.0]
  v_CN_N_km_s: [70.0, 0.0, 0.0]
sun:
  s_hat_N: [-0.5, 0.8660254037844386, 0.0]
  r_h_au: 1.0
comet:
  nucleus:
    shape: mesh
    mesh: 67p-like
    albedo: 0.05
  coma:
    afrho_cm: 1000.0
    activity: 1.0
stars:
  mag_limit: 8.0
  epoch_jyear: 2029.0
effects:
  stars: true
