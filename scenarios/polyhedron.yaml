# Paper Fig. 9: one polyhedral PV (an irregular, rotated tower given by its vertices) on the
# aircraft's reference path. Polytopes are where the dual formulation matters most: the
# gauge max_r (H d)_r is not differentiable, the polar-set form is.
name: polyhedron
description: Polyhedral PV from vertices (paper Section IV.A.3, Fig. 9)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 200.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 135.0
initial_input:
  mu_deg: 5.0
prohibited_volumes:
  - name: tower
    kind: polytope
    yaw_deg: 25.0
    vertices_m:            # a tapered six-sided tower, 320 m tall
      - [1500.0, -40.0, 0.0]
      - [1680.0, -80.0, 0.0]
      - [1780.0, 60.0, 0.0]
      - [1700.0, 220.0, 0.0]
      - [1520.0, 240.0, 0.0]
      - [1420.0, 100.0, 0.0]
      - [1560.0, 40.0, 320.0]
      - [1660.0, 30.0, 320.0]
      - [1690.0, 120.0, 320.0]
      - [1580.0, 160.0, 320.0]
