# A synthetic city block imported from GeoJSON building footprints (longitude/latitude
# around a stated origin, heights as a property): each footprint becomes an extruded convex
# prism; the L-shaped block is replaced by its convex hull (a warning says so), the twin
# towers are one MultiPolygon feature, the sky bridge starts 150 m up. The aircraft flies
# level at 150 m straight at tower-a.
name: city-block
description: Buildings from GeoJSON footprints (issue 6)
aircraft: b767-300
initial_state:
  xc_m: 0.0
  yc_m: 0.0
  zc_m: 150.0
  gamma_deg: 0.0
  chi_deg: 0.0
  V_mps: 130.0
initial_input:
  mu_deg: 0.0
footprints:
  - file: city-block.geojson
    coordinates: lonlat
    origin_lonlat: [-0.1278, 51.5074]
    height_property: height
    base_property: base
    name_property: name
