# The scaling world: 100,000 helicopters over a 30 km x 30 km procedural street grid (about
# 115,000 buildings of 10-150 m, taller towards the centre), 111 aircraft per km^2 on random
# origin-destination routes, each replaced by a new flight when it lands. No guidance (the
# engine's own cost); sensing and track conflict detection every 1 s, the separation monitor
# every 0.5 s, encounter prediction every 5 s, building clearance every 10 s. The separation
# cylinder is drone-sized (80 m / 20 m, NMAC 60 m / 15 m): at this density, in four cruise
# layers, city.yaml's 300 m / 60 m cylinder would hold about eight others of the same layer
# around a random point, and even 160 m / 32 m left 45 % of the initial traffic waiting on the
# ground for a conflict-free departure; with 80 m / 20 m all depart within the first steps. tools/bench_scaling.py flies this file from 1,000 to 100,000 aircraft at the same
# density (the city's side scaled with the count).
#   airspace run worlds/city_100k.yaml --duration 5
description: Procedural 30 km city, 100,000 helicopters at 111 per km^2, no guidance (scaling bench)
city:
  kind: procedural
  seed: 7
  extent_m: [30000, 30000]
  hospitals: 5
  height: {distribution: lognormal, min_m: 10, max_m: 150, median_m: 30, sigma: 0.6, centre_weight: 0.5}
  origin: {lat_deg: 35.6812, lon_deg: 139.7671, h_m: 0}
run:
  duration_s: 10
  dt_s: 0.1
  seed: 1
  record_every_s: 1.0
  allow_large: true
rates:
  sense_every_s: 1.0
  detect_every_s: 1.0
  monitor_every_s: 0.5
  encounter_every_s: 5.0
  clearance_every_s: 10.0
separation:
  horizontal_m: 80
  vertical_m: 20
  nmac_horizontal_m: 60
  nmac_vertical_m: 15
  lookahead_s: 60
fleets:
  - name: traffic
    count: 100000
    aircraft: ec135
    guidance: none
    routes:
      kind: random
      min_length_m: 1500
      max_length_m: 6000
      cruise_speed_mps: 50
