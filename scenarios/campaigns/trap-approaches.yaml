# The paper's Fig. 12 over a family of four-cylinder traps: along each trap's approach
# (the pilot's input held), every 1.2 s up to 12 s, the problem is solved from the reference, from
# zero and from the shift chain; where all fail, the backstop's escape and both turns
# look for a plan. A row is one trap: the states where shift solved and reference did
# not, the reverse, and the states no guess solved. `--summary` gives the rates with 95 %
# Wilson intervals over traps, for the paper's clearance (none: a point mass) and ours
# (half the wing span, 23.8 m), on the same traps.
#   avoidopt batch scenarios/campaigns/trap-approaches.yaml --workers 2 --summary
# About 41 min on 2 cores (0.08 cases/s, 2026-12-25): docs/2026-12-25-fig12.md has the answer.
name: trap-approaches
base: ../four-cylinders-trap.yaml
mode: approach
grid:
  safety.margin_m: [0.0, 23.8]
samples:
  count: 100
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
