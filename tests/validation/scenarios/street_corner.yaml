# A street corner below the rooftops with a non-cooperative drone emerging from a side street
# (the paper's wall encounter transplanted into a street; hand-checkable).
# The main street runs east along y < 0; the block north-west of the corner (x <= 0, y >= 0,
# 40 m tall) hides the side street x > 0, y > 0, and a block south of the main street
# (y <= -60 m, x <= 20 m) bounds it: the side street crosses the main street. The own drone flies east at 20 m (below the roofs) from (-150, y0)
# at 10 m/s, y0 = -10 m here (change with --set fleets.0.routes.start_m=[-150,Y0,20] and the
# waypoint). The intruder drone has no transponder and no avoidance: it comes south down the
# side street along x = 40 m from y = 50 m at 2.5 m/s, hidden behind the block until the
# line of sight clears the corner.
description: Street corner, non-cooperative drone from a side street
city:
  kind: boxes
  extent_m: [2000, 2000]
  boxes:
    - {center_m: [-200.0, 200.0], size_m: [400.0, 400.0], height_m: 40.0}
    - {center_m: [-240.0, -110.0], size_m: [520.0, 100.0], height_m: 40.0}
run: {duration_s: 45, dt_s: 0.1, seed: 0, record_every_s: 0.2}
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
      track_timeout_s: 0.1
fleets:
  - name: own
    count: 1
    aircraft: drone
    guidance: iafb
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [-150.0, -10.0, 20.0]
      start_speed_mps: 10.0
      start_heading_deg: 0.0
      waypoints: [[600.0, -10.0, 20.0, 10.0]]
  - name: intruder
    count: 1
    aircraft: drone
    guidance: none
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [40.0, 50.0, 20.0]
      start_speed_mps: 2.5
      start_heading_deg: -90.0
      waypoints: [[40.0, -100000.0, 20.0, 2.5]]
