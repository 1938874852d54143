# Paper Fig. 12 geometry: four infinite-height cylinders around the approach path. The
# aircraft flies wings-level straight at the first cylinder; escape needs a turn through a
# gap between cylinders while the terminal ray must clear all four. Used by the
# receding-horizon work to compare reference against shift initialisation.
name: four-cylinders-trap
description: Four infinite-height cylinders (paper Section IV.B, Fig. 12)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 300.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
prohibited_volumes:
  - name: ahead
    kind: cylinder
    center_xy_m: [1600.0, 0.0]
    radius_m: 200.0
  - name: left
    kind: cylinder
    center_xy_m: [1500.0, 600.0]
    radius_m: 200.0
  - name: right
    kind: cylinder
    center_xy_m: [1500.0, -600.0]
    radius_m: 200.0
  - name: beyond
    kind: cylinder
    center_xy_m: [2800.0, 350.0]
    radius_m: 250.0
