# Paper Fig. 7: a banked aircraft whose reference trajectory (pilot's input held) passes
# through the side of a 250 m hemisphere centred on the ground. The avoidance manoeuvre
# climbs over it and ends in a steady, wings-level climb.
name: hemisphere
description: Single hemispherical PV (paper Section IV.A.1, Fig. 7)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 150.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 10.0        # banked turn towards +y; alpha and throttle are trimmed
horizon:
  N: 50
  tf_s: 20.0
  integrator: rk2
prohibited_volumes:
  - name: dome
    kind: hemisphere
    center_m: [1500.0, 150.0, 0.0]
    radius_m: 250.0
