# A real dense district with towers: 1,492 OpenStreetMap footprints of east Midtown
# Manhattan (Kips Bay / Murray Hill) with the city's own height tags (1,227 outlines with
# `height`, 202 tower parts; roofs to 174 m), 5,114 convex prisms after the split
# (manhattan-midtown.README.md: source, licence and attribution).
# A B767 level at 100 m, wings level, heading east at American Copper West (165 m), with a
# 130 m ceiling: the way out is around the towers, not over them.
name: manhattan-midtown
description: Low pass at 100 m among the towers of a real dense district (issues 44, 45)
aircraft: b767-300
initial_state:
  xc_m: -2000.0
  yc_m: 182.0
  zc_m: 100.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
bounds:
  z_min_m: 60.0
  z_max_m: 130.0
  terminal_z_min_m: 60.0
# the cheapest offset of the reference that clears every tower (avoidopt/detour.py),
# measured here 2026-12-25: 120 -> 78 Ipopt iterations, the same minimum
init: detour
culling:
  # rows only where they can bind (avoidopt/ocp/reach.py), measured here 2026-12-24:
  # first solve 22.4 -> 16.2 s; the low-pass episode 25 -> 18 of 25 cycles late
  rows_by_reach: true
  # rows only near the path (avoidopt/ocp/near.py), from the detour, measured 2026-12-25:
  # every row 80 iterations; 20 m 65, 40 m 56, 60 m 45, 100 m 29; the same minimum
  rows_near_m: 100
solver:
  # a model of this district's C library built for 20-40 min at up to 7 GB of gcc each
  # (measured 2026-12-24: six at once held 21 GB of this machine's 24, beyond the commands
  # that started them; issue 45): CasADi's virtual machine instead
  codegen: false
footprints:
  - file: manhattan-midtown.geojson
    coordinates: lonlat
    origin_lonlat: [-73.975, 40.743]
    default_height_m: 15.0
simulation:
  duration_s: 30.0
  # a cold solve of this district takes 120 iterations in the helper beside the loop
  # (14.5 s): it runs beside the first cycles, which shift its plan once it is back
  # (measured 2026-12-25: 25 -> 14 of 25 cycles late; the 10 cycles after the first
  # shifted plan all on time, 15-48 iterations, 0.13-0.44 s)
  startup: helper
  # a shifted solve needs more than the default 0.3 s (a quarter of the 1.2 s)
  first_guess_share: 0.9
  pilot:
    kind: constant
  trigger:
    mode: last_chance
