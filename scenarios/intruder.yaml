# A moving PV (issue 4): an intruding aircraft's protected zone, modelled as an ellipsoid
# that flies head-on along our track at 120 m/s, 600 m up. Node constraints use its position
# at each node's time; the terminal ray uses the velocity relative to it.
name: intruder
description: Head-on intruder as a moving ellipsoid
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 600.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
prohibited_volumes:
  - name: intruder
    kind: ellipsoid
    center_m: [4200.0, 30.0, 600.0]
    semi_axes_m: [300.0, 150.0, 100.0]
    velocity_mps: [-120.0, 0.0, 0.0]
