# Higuchi, Ueno & Iwama (2011), Sec. 4: the evader flies east from (-150, y0) at 10 m/s past the
# end of a wall on the positive y axis; the intruder comes down x = 40 from (40, 50). The evader
# sees the intruder only when the line of sight clears the wall and the intruder is ahead.
#   airspace run worlds/paper_wall.yaml
#   airspace run worlds/paper_wall.yaml --set fleets.0.routes.start_m=[-150,-30,50]
#   airspace run worlds/paper_wall.yaml --set fleets.0.guidance=avoidance \
#     --set 'fleets.0.guidance_params={defaults: paper, max_track_age_s: 0.03}'   (w/o IAFB)
# `defaults: paper` gives the paper's values to every parameter left unset (R0 = 45 m, no
# vertical window, no TCPA horizon, Eq. 22 as printed); without it the plugins would size
# themselves from this file's `separation:` section, as in every other scenario.
# Parameters: plugins/airspace-guidance-paper and experiments/higuchi2011/README.md. The intruder
# flies at 2.5 m/s, not the printed 10 m/s (doubt D1 in experiments/higuchi2011/EQUATIONS.md); set fleets.1.routes.start_speed_mps=10
# and fleets.1.routes.waypoints=[[40,-100000,50,10]] for the literal case.
description: The paper's wall world (Higuchi et al. 2011), one evader and one intruder
city:
  kind: boxes
  boxes:
    # the wall x = 0, 0 <= y <= 1000 m, 0.2 m thick and taller than the flight altitude
    - {center_m: [0.0, 500.0], size_m: [0.2, 1000.0], height_m: 200.0}
  extent_m: [3000, 3000]
run:
  duration_s: 40
  dt_s: 0.02
  seed: 0
  record_every_s: 0.02
rates:
  sense_every_s: 0.02
  detect_every_s: 0.02
  clearance_every_s: 1.0
course_keeping:
  k_v_per_s: 0.2
  k_psi_per_s: 0.2
aircraft_types:
  paper:
    accel_max_mps2: 1.0
    accel_limit: box          # |a_x| <= 1 and |a_y| <= 1 separately (A-1)
    v_min_mps: 1.0
    v_max_mps: 30.0
    turn_rate_max_dps: 180.0  # the paper limits accelerations only
    radius_m: 1.0
    sensors:
      visual: {enabled: true, range_m: 3000.0, fov_deg: 180.0}   # forward half-plane (A-11)
      cooperative: {transponder: false, receiver: false}
      track_timeout_s: 0.03   # recognised only while seen (one sensing period)
# The paper's scale: its risk radius R0 is 45 m, so a "loss of separation" is counted inside
# 45 m (and 30 m vertically) and a near collision inside 15 m; the city defaults (300 m,
# 500 ft NMAC) would flag the whole encounter.
separation: {horizontal_m: 45, vertical_m: 30, lookahead_s: 30, nmac_horizontal_m: 15, nmac_vertical_m: 15}
fleets:
  - name: evader
    count: 1
    aircraft: paper
    guidance: iafb
    guidance_params:
      defaults: paper          # the paper's R0 = 45 m, no vertical window, no TCPA horizon, Eq. 22
      info_model: wall_corner
      wall_corner_m: [0.0, 0.0]
      wall_dir: [0.0, 1.0]
      max_track_age_s: 0.03
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [-150.0, 0.0, 50.0]
      start_speed_mps: 10.0
      start_heading_deg: 0.0
      waypoints: [[100000.0, 0.0, 50.0, 10.0]]
  - name: intruder
    count: 1
    aircraft: paper
    guidance: none
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [40.0, 50.0, 50.0]
      start_speed_mps: 2.5
      start_heading_deg: -90.0
      waypoints: [[40.0, -100000.0, 50.0, 2.5]]
