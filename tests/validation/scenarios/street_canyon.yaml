# A two-sided street canyon below the rooftops (hand-checkable).
# The street runs east-west along y = 0 and is 30 m wide: two solid blocks 40 m tall, 100 m deep
# and 2 km long have their facades at y = +15 m and y = -15 m. Two drones fly head-on along
# the street at 20 m (half the roof height), 10 m/s each, 2 m apart laterally (change with
# --set fleets.N.routes.start_m=...). They see each other (the street is straight, nothing
# occludes the line of sight) but cannot leave the street sideways: the only way past is within
# 14 m of the centre line (facade minus the rotor radius). The separation below is the paper's
# scale (45 m), larger than the street is wide, so a law that turns to gain horizontal distance
# steers towards a facade.
description: Street canyon, head-on encounter below the roofs
city:
  kind: boxes
  extent_m: [3000, 3000]
  boxes:
    - {center_m: [0.0, 65.0], size_m: [2000.0, 100.0], height_m: 40.0}
    - {center_m: [0.0, -65.0], size_m: [2000.0, 100.0], height_m: 40.0}
run: {duration_s: 80, dt_s: 0.1, seed: 0, record_every_s: 0.5}
rates: {sense_every_s: 0.1, detect_every_s: 0.1, clearance_every_s: 0.5}
course_keeping: {k_v_per_s: 0.2, k_psi_per_s: 0.2}
separation: {horizontal_m: 45, vertical_m: 30, lookahead_s: 30, nmac_horizontal_m: 15, nmac_vertical_m: 15}
aircraft_types:
  drone:
    accel_max_mps2: 1.0
    accel_limit: box
    v_min_mps: 1.0
    v_max_mps: 20.0
    climb_max_mps: 3.0
    descent_max_mps: 3.0
    turn_rate_max_dps: 90.0
    radius_m: 1.0
    sensors:
      visual: {enabled: true, range_m: 1000.0, fov_deg: 180.0}
      cooperative: {transponder: false, receiver: false}
      track_timeout_s: 0.5
fleets:
  - name: east
    count: 1
    aircraft: drone
    guidance: avoidance
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [-300.0, 1.0, 20.0]
      start_speed_mps: 10.0
      start_heading_deg: 0.0
      waypoints: [[450.0, 1.0, 20.0, 10.0]]
  - name: west
    count: 1
    aircraft: drone
    guidance: avoidance
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [300.0, -1.0, 20.0]
      start_speed_mps: 10.0
      start_heading_deg: 180.0
      waypoints: [[-450.0, -1.0, 20.0, 10.0]]
