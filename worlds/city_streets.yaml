# Street traffic in a procedural city: drones follow the city's own street grid (20 m wide
# streets between 45 m lots), below the rooftops, at altitude layers by heading.
#   airspace run worlds/city_streets.yaml --out results/city_streets
description: Procedural city, drones on street routes below the rooftops, layered by heading
city:
  kind: procedural
  seed: 7
  extent_m: [3000, 3000]
  hospitals: 3
  height: {distribution: lognormal, min_m: 10, max_m: 150, median_m: 30, sigma: 0.6, centre_weight: 0.5}
  origin: {lat_deg: 35.6812, lon_deg: 139.7671, h_m: 0}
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
# Tight course keeping for streets (see worlds/helsinki_streets.yaml).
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
    count: 500
    aircraft: drone
    guidance: none
    routes:
      kind: streets          # network: auto is the procedural city's street grid
      min_length_m: 500
      max_length_m: 2500
      cruise_speed_mps: 12
      turn_speed_mps: 3
      layers: 4              # heading sectors of 90 deg: east, north, west, south
      layer_base_m: 3        # layers at 3, 5, 7 and 9 m above the ground
      layer_step_m: 2
      roof_margin_m: 1       # each layer at least 1 m below the rooftop height of its street
