# The procedural city of city.yaml in a westerly wind: 10 m/s at 100 m above the ground, weaker
# near the ground (power-law shear, exponent 0.2), with gusts of 1.5 m/s (standard deviation)
# carried along with the wind. Aircraft fly relative to the air: they crab into the crosswind to
# hold their routes over the ground, are faster over the ground downwind than upwind, and hover
# over their pads into the wind. trajectories.parquet gains airspeed_mps, ground_speed_mps,
# wind_x_mps and wind_y_mps.
#   airspace run worlds/city_wind.yaml --agents 200
description: Procedural city in a sheared, gusty westerly wind; risk-function avoidance
city:
  kind: procedural
  seed: 7
  extent_m: [8000, 8000]
  hospitals: 5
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
separation:
  horizontal_m: 300
  vertical_m: 60
  lookahead_s: 60
wind:
  speed_mps: 10        # at ref_height_m
  from_deg: 270        # blowing from the west (meteorological: clockwise from north)
  profile: power       # uniform | power | log
  ref_height_m: 100
  exponent: 0.2
  gusts: {std_mps: 1.5, length_m: 400}
fleets:
  - name: traffic
    count: 200
    aircraft: ec135
    # The paper's RCPA/TCPA risk-function avoidance (R0, vertical window and TCPA horizon from
    # `separation:`). The baseline without avoidance: --set fleets.0.guidance=none; every plugin
    # on the same traffic: airspace compare worlds/city.yaml -g none,avoidance,iafb,mvp,tcas
    guidance: avoidance
    routes:
      kind: random
      min_length_m: 1500
      max_length_m: 6000
      cruise_speed_mps: 50
