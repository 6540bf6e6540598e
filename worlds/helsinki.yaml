# Central Helsinki (Kluuvi / Kaartinkaupunki): 446 real OpenStreetMap buildings.
# Map data (c) OpenStreetMap contributors, ODbL 1.0 (https://www.openstreetmap.org/copyright);
# see worlds/README.md. Heights: OSM `height`, else levels x 3 m, else building parts; the
# remaining 279 buildings get default_height_m (reported by `airspace world info`).
city:
  kind: geojson
  path: data/helsinki_buildings.geojson
  origin: {lat_deg: 60.1716, lon_deg: 24.9443, h_m: 0}
  default_height_m: 12
  height_property: height_m
  min_height_property: min_height_m
  helipads:
    # Ground pads on open squares (Senate Square, Kansalaistori park edge, Market Square),
    # each at least 35 m from any footprint.
    - {name: Senaatintori, lat_deg: 60.16950, lon_deg: 24.95230}
    - {name: Kansalaistori, lat_deg: 60.17470, lon_deg: 24.93670}
    - {name: Kauppatori, lat_deg: 60.16760, lon_deg: 24.95310}
run:
  duration_s: 600
  seed: 1
# The traffic, stated (a scenario without `fleets:` flies the schema's default: 200 ec135 on
# random 1-4 km routes, which over these 1.4 km x 2.1 km is a stress test, not a picture).
# 40 helicopters stay airborne on 0.6-2 km routes across the centre, no avoidance guidance.
fleets:
  - name: traffic
    count: 40
    aircraft: ec135
    guidance: none
    routes:
      kind: random
      min_length_m: 600
      max_length_m: 2000
      cruise_speed_mps: 40
