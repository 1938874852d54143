# A hostile pilot steering at a tower from random starts: the override must fire in time
# and keep the aircraft out of the tower and its annex.
#   avoidopt batch scenarios/campaigns/hostile-pilot-encounters.yaml --workers 2 --summary
name: hostile-pilot-encounters
base: ../hostile-pilot.yaml
mode: simulate
grid:
  simulation.duration_s: [40.0]
samples:
  count: 25
  seed: 9
  fields:
    initial_state.yc_m: {uniform: [-500.0, 500.0]}
    initial_state.chi_deg: {uniform: [-30.0, 30.0]}
    initial_state.V_mps: {uniform: [120.0, 145.0]}
    prohibited_volumes.0.center_m: {uniform: [[3600.0, -300.0, 200.0], [4400.0, 300.0, 200.0]]}
