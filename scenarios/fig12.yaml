# The paper's Fig. 12 (Section IV.B): four infinite-height cylinders, the B767 flying at
# them with the pilot's input held. At t0 = 1.2 s the problem started from the reference
# trajectory is not converged after 500 Ipopt iterations (the paper's words), and from zero
# it ends infeasible; started from the shift of the t0 = 0 solution, it solves in 20.
#   avoidopt reproduce fig12 --plot fig12.png
#
# The paper does not publish its geometry. This trap is a draw of the trap family, not a
# layout tuned until the failure appeared: case 65 of scenarios/campaigns/
# trap-approaches.yaml (seed 12; cases 65 and 165, at both clearances), whose campaign
# reports how often the shift chain solves where the reference fails, and the reverse.
# The transcription and the solver's limit are the paper's: 50 intervals over 20 s, RK2,
# 500 iterations. The clearance is avoidopt's: half the wing span kept, the path between
# the nodes checked. With the paper's point mass at the nodes only
# (`avoidopt reproduce fig12 --paper`) the same state shows the same, reference 500
# iterations and shift 18; but then the plan from t0 = 0 cuts 1.5 m into `ahead` between
# two nodes, and its certificate fails. docs/2026-12-25-fig12.md has the map of settings
# and the campaign.
name: fig12
description: Four infinite-height cylinders, a draw where reference initialisation fails (paper Fig. 12)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: -51.13496664331467
  zc_m: 300.0
  gamma_deg: 0.0
  chi_deg: 2.8214332357575476
  V_mps: 128.47098324903084
initial_input:
  mu_deg: 0.0
horizon: {N: 50, tf_s: 20.0, integrator: rk2}
solver:
  ipopt: {max_iter: 500}
prohibited_volumes:
  - name: ahead
    kind: cylinder
    center_xy_m: [1501.8038581428912, -20.124180128255205]
    radius_m: 231.97922314786746
  - name: left
    kind: cylinder
    center_xy_m: [1391.1369154883753, 519.6004013703011]
    radius_m: 233.32522590999233
  - name: right
    kind: cylinder
    center_xy_m: [1591.4745656463633, -462.43865981994196]
    radius_m: 232.8798022693868
  - name: beyond
    kind: cylinder
    center_xy_m: [2907.0447477017424, 135.96610078516278]
    radius_m: 210.09742628874653
