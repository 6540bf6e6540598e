# A procedural city: 4 km x 4 km street grid, about 2,000 buildings of 10-150 m, hospitals with
# rooftop helipads. 200 helicopters fly origin-destination routes above the rooftops; each is
# replaced by a new flight when it lands, so 200 stay airborne.
#   airspace run worlds/city.yaml --agents 200
description: Procedural city, helicopter traffic on random origin-destination routes
city:
  kind: procedural
  seed: 7
  extent_m: [4000, 4000]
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
    guidance: none
    routes:
      kind: random
      min_length_m: 1500
      max_length_m: 4500
      cruise_speed_mps: 50
