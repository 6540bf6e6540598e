# Doctor-heli (HEMS) missions over central Helsinki: 446 real OpenStreetMap buildings.
# Map data (c) OpenStreetMap contributors, ODbL 1.0 (https://www.openstreetmap.org/copyright);
# see worlds/README.md. The world extent is widened to 5 km x 5 km round the centre so that the
# base hospital fits: the Doctor-heli is based at Meilahti (HUS Meilahti hospital area,
# approximate position, ground pad; the buildings outside the OSM extract are not modelled),
# patients go to the nearest of Meilahti, Toolo hospital (approximate) and the three ground pads
# on the centre's squares of worlds/helsinki.yaml. Incidents concentrate on the centre.
# Background traffic as in worlds/doctor_heli_city.yaml.
#   airspace run worlds/doctor_heli_helsinki.yaml
description: Doctor-heli missions over central Helsinki with helicopter and drone traffic
city:
  kind: geojson
  path: data/helsinki_buildings.geojson
  origin: {lat_deg: 60.1716, lon_deg: 24.9443, h_m: 0}
  default_height_m: 12
  height_property: height_m
  min_height_property: min_height_m
  extent_m: [5000, 5000]
  helipads:
    - {name: Meilahti, lat_deg: 60.19030, lon_deg: 24.90360}
    - {name: Toolo, lat_deg: 60.18260, lon_deg: 24.92220}
    - {name: Senaatintori, lat_deg: 60.16950, lon_deg: 24.95230}
    - {name: Kansalaistori, lat_deg: 60.17470, lon_deg: 24.93670}
    - {name: Kauppatori, lat_deg: 60.16760, lon_deg: 24.95310}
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
    - {helipad: Meilahti, aircraft: 2}
  receiving: [Meilahti, Toolo]
  dispatch_rate_per_h: 4.0
  incidents:
    distribution: density
    hotspots:
      - {center_m: [0, 0], sigma_m: 700, weight: 3}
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
