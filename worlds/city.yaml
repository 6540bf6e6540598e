# A procedural city: 8 km x 8 km street grid, about 8,000 buildings of 10-150 m (taller towards
# the centre), five hospitals with rooftop helipads. 200 helicopters fly origin-destination
# routes above the rooftops; each is replaced by a new flight when it lands, so 200 stay
# airborne, avoiding each other with the seed paper's risk-function law (`avoidance`).
# --agents raises the count; departures are conflict-free, and about 1,800 helicopters fit into
# these 8 km with the 300 m / 60 m separation (the others wait, and the run's summary says how
# many): for 10,000 and more, worlds/city_100k.yaml (drone-sized separation, larger city).
#   airspace run worlds/city.yaml --agents 200
description: Procedural city, helicopter traffic on random origin-destination routes, risk-function avoidance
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
