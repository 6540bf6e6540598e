# Doctor-heli (Japanese HEMS) missions over a procedural city, with background traffic.
# 4 km x 4 km street grid, lognormal building heights (median 30 m, at most 120 m: a mid-rise
# city), three hospitals with rooftop helipads. Hospital A and B are Doctor-heli bases; patients
# go to the nearest of the three. Background traffic: news/police helicopters on
# origin-destination routes, sightseeing loops, and small non-cooperative drones below 150 m.
#   airspace run worlds/doctor_heli_city.yaml
# Densities: --set fleets.1.count=N (helicopters), fleets.2.count=N (drones),
#            missions.loops.0.count=N (sightseeing loops). experiments/doctor_heli sweeps them.
description: Doctor-heli missions over a procedural city with helicopter and drone traffic
city:
  kind: procedural
  seed: 7
  extent_m: [4000, 4000]
  origin: {lat_deg: 35.6812, lon_deg: 139.7671, h_m: 0}
  height: {distribution: lognormal, min_m: 8, max_m: 120, median_m: 30, sigma: 0.6, centre_weight: 0.5}
  hospitals:
    - {name: Hospital A, center_m: [0, 1200], height_m: 35}
    - {name: Hospital B, center_m: [-1040, -600], height_m: 35}
    - {name: Hospital C, center_m: [1040, -600], height_m: 35}
run:
  duration_s: 3600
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
aircraft_types:
  # BK117 C-2 / EC145-like Doctor-heli: cruise 246 km/h; 0.2 g horizontal acceleration
  bk117:
    accel_max_mps2: 2.0
    v_max_mps: 70.0
    climb_max_mps: 7.6
    descent_max_mps: 7.6
    radius_m: 5.5
  # light helicopter (news, police, sightseeing)
  ec135: {accel_max_mps2: 1.5, v_max_mps: 65.0, radius_m: 5.1}
  # small multirotor drone: no transponder, no receiver, visual sensing only
  drone:
    accel_max_mps2: 3.0
    v_min_mps: 0.0
    v_max_mps: 20.0
    climb_max_mps: 5.0
    descent_max_mps: 3.0
    vz_accel_max_mps2: 3.0
    turn_rate_max_dps: 90.0
    radius_m: 0.5
    sensors:
      visual: {range_m: 500.0}
      cooperative: {transponder: false, receiver: false}
fleets:
  - name: doctor_heli
    count: 0            # spawned by missions:
    aircraft: bk117
    guidance: mvp
    priority: 10
    replace_on_arrival: false
  - name: helicopters   # news / police / transfer flights
    count: 20
    aircraft: ec135
    guidance: mvp
    routes: {kind: random, endpoints: free, min_length_m: 1500, max_length_m: 4500,
             cruise_speed_mps: 50, cruise_alt_min_m: 150, cruise_alt_max_m: 600}
  - name: drones        # hobby / delivery drones: no avoidance, no transponder
    count: 70
    aircraft: drone
    guidance: none
    routes: {kind: random, endpoints: free, min_length_m: 500, max_length_m: 2500,
             cruise_speed_mps: 12, cruise_clearance_m: 15, clearance_radius_m: 10,
             cruise_alt_min_m: 30, cruise_alt_max_m: 145, layer_step_m: 5}
  - name: sightseeing   # loops, flown by missions.loops
    count: 0
    aircraft: ec135
    guidance: mvp
    replace_on_arrival: false
missions:
  fleet: doctor_heli
  bases:
    - {helipad: Hospital A helipad, aircraft: 1}
    - {helipad: Hospital B helipad, aircraft: 1}
  dispatch_rate_per_h: 4.0
  incidents:
    distribution: density
    hotspots:
      - {center_m: [0, 0], sigma_m: 900, weight: 2}
      - {center_m: [1200, 1200], sigma_m: 500, weight: 1}
    uniform_weight: 1.0
    margin_m: 20
  liftoff_delay_s: 300
  on_scene_s: 900
  handover_s: 300
  cruise_speed_mps: 60
  cruise_agl_m: 300
  loops:
    - {fleet: sightseeing, count: 10, radius_min_m: 300, radius_max_m: 800,
       alt_min_m: 150, alt_max_m: 450, speed_mps: 40}
