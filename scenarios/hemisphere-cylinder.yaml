# Paper Fig. 8: the hemisphere case plus an infinite-height cylinder placed on the projected
# path (terminal ray) of the hemisphere-only solution, 800 m beyond its final point (of the
# solution with the default cost, airspeed deviations in hm/s: it ends at (2468, 316) m
# heading 14.6 deg; with them in m/s it ends at (2586, 159) m heading 11.0 deg). The
# terminal ray condition must now steer the end state so that its straight-line extension
# passes beside the cylinder.
name: hemisphere-cylinder
description: Hemispherical and infinite-height cylindrical PVs (paper Section IV.A.2, Fig. 8)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 150.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 10.0
prohibited_volumes:
  - name: dome
    kind: hemisphere
    center_m: [1500.0, 150.0, 0.0]
    radius_m: 250.0
  - name: mast
    kind: cylinder          # no height_m: infinite height
    center_xy_m: [3242.0, 518.0]
    radius_m: 150.0
