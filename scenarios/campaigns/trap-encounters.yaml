# Randomised four-cylinder traps (paper Fig. 12), each flown in closed loop with every
# initialisation of the loop's solves (the same traps for each: shared draws). A row is one
# episode: safe, trigger time, solves, deadline misses, solve-time percentiles, clearance.
#   avoidopt batch scenarios/campaigns/trap-encounters.yaml --workers 1 --summary
# One worker on two cores leaves each episode a core for its second guess (the default
# simulation.second_guess: auto races one there): the loop's real-time figures. Two
# workers run twice as many episodes at once, each with the sequential loop.
name: trap-encounters
base: ../four-cylinders-trap.yaml
mode: simulate
grid:
  simulation.init: [zero, reference, shift, shift-duals]
  simulation.duration_s: [24.0]
samples:
  count: 200
  seed: 12
  shared: true
  fields:
    # ahead, left, right (the gaps between them) and beyond: positions (m) and radii (m)
    prohibited_volumes.0.center_xy_m: {uniform: [[1400.0, -100.0], [1800.0, 100.0]]}
    prohibited_volumes.0.radius_m: {uniform: [150.0, 250.0]}
    prohibited_volumes.1.center_xy_m: {uniform: [[1300.0, 450.0], [1700.0, 750.0]]}
    prohibited_volumes.1.radius_m: {uniform: [150.0, 250.0]}
    prohibited_volumes.2.center_xy_m: {uniform: [[1300.0, -750.0], [1700.0, -450.0]]}
    prohibited_volumes.2.radius_m: {uniform: [150.0, 250.0]}
    prohibited_volumes.3.center_xy_m: {uniform: [[2500.0, 100.0], [3100.0, 600.0]]}
    prohibited_volumes.3.radius_m: {uniform: [200.0, 300.0]}
    # the approach: lateral offset (m), heading (deg), airspeed (m/s)
    initial_state.yc_m: {uniform: [-100.0, 100.0]}
    initial_state.chi_deg: {uniform: [-5.0, 5.0]}
    initial_state.V_mps: {uniform: [120.0, 145.0]}
