# Paper Fig. 10: a representative urban scene with PVs of every kind. The reference
# trajectory (pilot's input held) flies into the rotated office tower.
name: urban
description: Urban environment with mixed PV kinds (paper Section IV.A.4, Fig. 10)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 180.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 140.0
initial_input:
  mu_deg: 3.0
prohibited_volumes:
  - name: office-tower
    kind: box
    center_m: [1300.0, 60.0, 150.0]
    size_m: [120.0, 80.0, 300.0]
    yaw_deg: 30.0
  - name: gas-holder
    kind: cylinder
    center_xy_m: [1900.0, -250.0]
    radius_m: 90.0
    base_z_m: 0.0
    height_m: 260.0
  - name: hotel
    kind: prism
    footprint_xy_m: [[2150.0, 200.0], [2290.0, 180.0], [2320.0, 300.0], [2200.0, 340.0]]
    height_m: 220.0
  - name: stadium
    kind: hemisphere
    center_m: [2600.0, -120.0, 0.0]
    radius_m: 200.0
  - name: wedge
    kind: polytope              # A p <= b: a ramp-shaped block, centre found automatically
    A: [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0], [0.6, 0.0, 0.8]]
    b: [3150.0, -2950.0, 300.0, -100.0, 0.0, 2010.0]
  - name: balloon-zone
    kind: ellipsoid
    center_m: [1700.0, 380.0, 320.0]
    semi_axes_m: [150.0, 100.0, 80.0]
    yaw_deg: -20.0
  - name: substation
    kind: ball
    p: 4
    center_m: [800.0, -320.0, 60.0]
    radius_m: 120.0
  - name: radio-mast
    kind: cylinder              # infinite height
    center_xy_m: [3500.0, -250.0]
    radius_m: 100.0
  - name: warehouse
    kind: box
    center_m: [3200.0, 520.0, 60.0]
    size_m: [160.0, 120.0, 120.0]
