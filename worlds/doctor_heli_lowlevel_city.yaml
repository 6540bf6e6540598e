# Doctor-heli (HEMS) missions with a low-level scene approach in a procedural city whose streets
# carry drone traffic below the rooftops (worlds/city_streets.yaml's drones). The Doctor-heli
# cruises above the roofs, descends into the street over an entry node at most 300 m (along the
# streets) from the scene, follows the streets 12 m above the ground to the scene and lands
# there; it leaves the scene the same way (missions.approach). Drones fly layers 3-9 m above
# the ground by heading and never avoid. Street flying needs tight course keeping (as in the
# streets worlds), for the helicopter too.
#   airspace run worlds/doctor_heli_lowlevel_city.yaml
# Street drones: --set fleets.1.count=N; Remote ID broadcast by the drones: fleets.1.remote_id=true
# (the Doctor-heli's receiver is on). experiments/doctor_heli/study.py --lowlevel sweeps them.
description: Doctor-heli missions with a low-level approach among street drones, procedural city
city:
  kind: procedural
  seed: 7
  extent_m: [3000, 3000]
  height: {distribution: lognormal, min_m: 10, max_m: 150, median_m: 30, sigma: 0.6, centre_weight: 0.5}
  origin: {lat_deg: 35.6812, lon_deg: 139.7671, h_m: 0}
  hospitals:
    - {name: Hospital A, center_m: [0, 900], height_m: 35}
    - {name: Hospital B, center_m: [-780, -450], height_m: 35}
    - {name: Hospital C, center_m: [780, -450], height_m: 35}
run:
  duration_s: 1800
  dt_s: 0.1
  seed: 1
  record_every_s: 1.0
rates:
  sense_every_s: 0.5
  detect_every_s: 0.5
# Separation in the streets, where a helicopter meets small drones: loss of separation inside
# 30 m horizontally and 10 m vertically, NMAC inside 10 m and 5 m.
separation:
  horizontal_m: 30
  vertical_m: 10
  lookahead_s: 10
  nmac_horizontal_m: 10
  nmac_vertical_m: 5
# As worlds/city_streets.yaml, with the altitude switch tightened to 2 m so that the descent
# into a street ends at the approach level before the aircraft moves on.
course_keeping:
  switch_radius_m: 2
  arrive_radius_m: 3
  dz_switch_m: 2
  k_psi_per_s: 1.0
  k_v_per_s: 1.0
  decel_fraction: 0.3
aircraft_types:
  bk117:
    accel_max_mps2: 2.0
    v_max_mps: 70.0
    climb_max_mps: 7.6
    descent_max_mps: 7.6
    radius_m: 5.5
    sensors:
      remote_id: {receiver: true, range_m: 300}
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
  - name: doctor_heli
    count: 0            # spawned by missions:
    aircraft: bk117
    guidance: mvp
    priority: 10
    replace_on_arrival: false
  - name: street-drones
    count: 300
    aircraft: drone
    guidance: none
    remote_id: false
    # course keeping along the streets, no plugin: the building guard would only re-check
    # course keeping's commands (no collision without it in 150 drones x 300 s), at a cost
    building_guard: false
    routes:
      kind: streets
      min_length_m: 500
      max_length_m: 2500
      cruise_speed_mps: 12
      turn_speed_mps: 3
      layers: 4
      layer_base_m: 3
      layer_step_m: 2
      roof_margin_m: 1
missions:
  fleet: doctor_heli
  bases:
    - {helipad: Hospital A helipad, aircraft: 4}
    - {helipad: Hospital B helipad, aircraft: 4}
    - {helipad: Hospital C helipad, aircraft: 4}
  dispatch_rate_per_h: 4.0
  incidents:
    distribution: density
    hotspots:
      - {center_m: [0, 0], sigma_m: 700, weight: 2}
    uniform_weight: 1.0
    margin_m: 20
  liftoff_delay_s: 300
  on_scene_s: 900
  handover_s: 300
  cruise_speed_mps: 60
  cruise_agl_m: 300
  approach:
    distance_m: 300
    height_m: 12
    speed_mps: 10
    turn_speed_mps: 3
    wall_clearance_m: 3
    link_m: 150
