# Random head-on and crossing intruders (a moving ellipsoid), flown in closed loop with the
# default shift initialisation: where it starts, how fast it comes, and how far off axis.
#   avoidopt batch scenarios/campaigns/intruder-encounters.yaml --workers 2 --summary
name: intruder-encounters
base: ../intruder.yaml
mode: simulate
grid:
  simulation.duration_s: [30.0]
samples:
  count: 25
  seed: 7
  fields:
    prohibited_volumes.0.center_m: {uniform: [[3500.0, -200.0, 550.0], [5000.0, 200.0, 650.0]]}
    prohibited_volumes.0.velocity_mps: {uniform: [[-150.0, -20.0, -2.0], [-80.0, 20.0, 2.0]]}
    initial_state.chi_deg: {uniform: [-5.0, 5.0]}
