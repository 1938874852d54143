# A hostile pilot (paper Section I): flying away at first, the pilot turns at a tower and
# dives at its middle (pursuit guidance). The outer loop solves every 1.2 s; the override
# fires at the last cycle from which an avoidance plan is known to exist, flies that plan,
# and returns control afterwards -- when the pilot turns back for another attempt.
name: hostile-pilot
description: Pursuit at a tower; the override must fire and avoid it (Section II.D)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 300.0
  gamma_deg: 0.0
  chi_deg: 20.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
prohibited_volumes:
  - name: tower
    kind: box
    center_m: [4000.0, 0.0, 200.0]
    size_m: [120.0, 120.0, 400.0]
  - name: annex
    kind: cylinder
    center_xy_m: [3700.0, 700.0]
    radius_m: 120.0
    height_m: 180.0
simulation:
  duration_s: 45.0
  cycle_s: 1.2
  pilot:
    kind: pursuit
    target: tower
  trigger:
    mode: last_chance
