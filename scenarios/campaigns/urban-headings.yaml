# 300 cases around the urban scene: every combination of initial heading and airspeed,
# each with 20 seeded draws of lateral offset and bank angle.
name: urban-headings
base: ../urban.yaml
grid:
  initial_state.chi_deg: [-6.0, -3.0, 0.0, 3.0, 6.0]
  initial_state.V_mps: [125.0, 135.0, 145.0]
samples:
  count: 20
  seed: 2026
  fields:
    initial_state.yc_m: {uniform: [-60.0, 60.0]}
    initial_input.mu_deg: {uniform: [-5.0, 5.0]}
