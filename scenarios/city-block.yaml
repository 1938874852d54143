# A synthetic city block imported from GeoJSON building footprints (longitude/latitude
# around a stated origin, heights as OSM tags them: `height` the roof, `base` here the
# base above ground): each footprint becomes extruded convex prisms; the L-shaped block is
# split into two convex pieces (l-block/1, l-block/2) that cover it exactly, the twin
# towers are one MultiPolygon feature, the sky bridge spans 150-180 m. The aircraft flies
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
    min_height_property: base
    name_property: name
