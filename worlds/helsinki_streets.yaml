# Street traffic in central Helsinki: drones follow the OpenStreetMap street network of the
# shipped extract (data/helsinki_center.osm.pbf; reading it needs the optional osmium package,
# pip install 'airspace[osm]'), below the rooftops, at altitude layers by heading.
#   airspace run worlds/helsinki_streets.yaml --out results/helsinki_streets
# Map data (c) OpenStreetMap contributors, ODbL 1.0 (see worlds/README.md).
description: Central Helsinki, drones on street routes below the rooftops, layered by heading
city:
  kind: geojson
  path: data/helsinki_buildings.geojson
  origin: {lat_deg: 60.1716, lon_deg: 24.9443, h_m: 0}
  default_height_m: 12
  height_property: height_m
  min_height_property: min_height_m
run:
  duration_s: 600
  dt_s: 0.1
  seed: 1
  record_every_s: 1.0
rates:
  sense_every_s: 0.5
  detect_every_s: 0.5
# Separation for small drones in streets: 15 m horizontally, 1.5 m vertically (adjacent
# layers, 2 m apart, are separated); NMAC at 5 m and 1 m.
separation:
  horizontal_m: 15
  vertical_m: 1.5
  lookahead_s: 10
  nmac_horizontal_m: 5
  nmac_vertical_m: 1
# Street flying needs tight course keeping: fly-by waypoints switch within 2 m (not 60 m, which
# would cut every corner through a building), landings end within 3 m of the node, and the
# heading and speed loops are five times faster than the helicopter default; planned
# decelerations (before turns and landings) use 30 % of the acceleration limit, so the speed
# loop's lag stays below 1 m/s.
course_keeping:
  switch_radius_m: 2
  arrive_radius_m: 3
  k_psi_per_s: 1.0
  k_v_per_s: 1.0
  decel_fraction: 0.3
aircraft_types:
  drone:
    accel_max_mps2: 3.0
    v_max_mps: 20.0
    climb_max_mps: 3.0
    descent_max_mps: 2.0
    vz_accel_max_mps2: 2.0
    turn_rate_max_dps: 120.0
    radius_m: 0.5
    sensors:
      visual: {range_m: 150.0}
      cooperative: {transponder: false, receiver: false}
fleets:
  - name: street-drones
    count: 200
    aircraft: drone
    guidance: none
    routes:
      kind: streets
      network: osm_pbf
      path: data/helsinki_center.osm.pbf
      min_length_m: 400
      max_length_m: 2000
      cruise_speed_mps: 10
      turn_speed_mps: 3
      layers: 4              # heading sectors of 90 deg: east, north, west, south
      layer_base_m: 3        # layers at 3, 5, 7 and 9 m above the ground
      layer_step_m: 2
      roof_margin_m: 2       # each layer at least 2 m below the rooftop height of its street
      corridor_m: 15         # (the median roof of the buildings within 15 m)
      wall_clearance_m: 2
