# Inside the coma: 10 km from a 2 km spherical nucleus, looking past its limb into the
# dust (R_max = 1000 km bounds the coma). The limb crosses the frame.
name: inside
pose:
  r_CN_N_km: [0.0, 10.0, 0.0]
  look_at_N_km: [2.3, 0.0, 0.0]
  v_CN_N_km_s: [70.0, 0.0, 0.0]
sun:
  s_hat_N: [-0.5, 0.8660254037844386, 0.0]
  r_h_au: 1.0
comet:
  nucleus:
    shape: sphere
    radius_km: 2.0
    albedo: 0.05
  coma:
    afrho_cm: 1000.0
    activity: 1.0
    R_max_km: 1000.0
stars:
  mag_limit: 8.0
effects:
  stars: true
