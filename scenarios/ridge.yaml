# Low flight toward the ridges of the Jacksboro fault region, Tennessee: the USGS 3 arc-second
# elevation model matplotlib ships as sample data (jacksboro.README.md: source, public
# domain). A B767 at 620 m, heading west over the valley floor (340-450 m) toward ground
# rising to 650 m within the horizon (900 m beyond): the level reference flies into it.
name: ridge
description: Low flight toward rising terrain, USGS DEM of the Jacksboro fault region (issue 49)
aircraft: b767-300
initial_state:
  xc_m: 3300.0
  yc_m: -830.0
  zc_m: 620.0
  gamma_deg: 0.0
  chi_deg: 180.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
bounds:
  z_min_m: 300.0
  terminal_z_min_m: 300.0
terrain:
  file: jacksboro.tif
  coordinates: lonlat
  origin_lonlat: [-84.25, 36.59]
