# A real district: 961 OpenStreetMap building footprints around the University of Buea
# (Cameroon), as exported (buea-campus.README.md: source, licence and attribution).
# Blank and repeated names, storeys on 18 buildings and no heights: the 943 others take a
# default 15 m roof (five storeys, taller than any tagged one); non-convex footprints are
# split into convex pieces, the courtyard left open.
name: buea-campus
description: Low pass over 961 real OSM buildings (issue 32)
aircraft: b767-300
initial_state:
  xc_m: -1200.0
  yc_m: 0.0
  zc_m: 100.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
bounds:
  z_min_m: 45.0       # a floor for every node: 30 m above the tallest roof, less clearance
footprints:
  - file: buea-campus.geojson
    coordinates: lonlat
    origin_lonlat: [9.289, 4.149]
    default_height_m: 15.0
