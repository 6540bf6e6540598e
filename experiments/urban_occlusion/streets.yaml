# Part B of the urban-occlusion study: drones on street routes below the rooftops, in central
# Helsinki (OpenStreetMap streets and buildings) and in the procedural city's street grid, with
# five guidance laws and two equipage mixes, on paired seeds (same seed = same demand).
#   python experiments/urban_occlusion/run.py --part streets        # runs this, then the tables
#   airspace sweep experiments/urban_occlusion/streets.yaml --workers 1 --out results/urban_occlusion/streets
# Reading the Helsinki street network needs the optional osmium package (pip install 'airspace[osm]').
name: urban_occlusion_streets
scenarios:
  helsinki: ../../worlds/helsinki_streets.yaml
  city: ../../worlds/city_streets.yaml
set:
  - fleets.0.count=60
  - run.duration_s=240
  - run.record_every_s=2
  # every law decides at the sensing rate (0.5 s; tracks change no faster); the building guard
  # and the dynamics still run every 0.1 s step
  - fleets.0.decide_every_s=0.5
grid:
  equipage:
    # non-cooperative: no transponder, no Remote ID (the worlds' own setting): only line of
    # sight (the visual sensor, 150 m, 240 deg, blocked by buildings) sees other drones
    noncoop: []
    # cooperative: every drone carries a transponder and its receiver (the cooperative link,
    # 10 km, 1 Hz, 5 % dropout, not blocked by buildings; TCAS uses only this source) and
    # broadcasts and receives Remote ID (300 m, 1 Hz, blocked by buildings), beside its eyes
    coop:
      - aircraft_types.drone.sensors.cooperative.receiver=true
      - fleets.0.transponder=true
      - aircraft_types.drone.sensors.remote_id.receiver=true
      - fleets.0.remote_id=true
plugins:
  names: [none, avoidance, iafb, mvp, tcas]
  # IAFB's ray fan with 32 rays instead of 128 (cost; its I_L converges as n_rays^-2 plus a
  # bisected silhouette per building edge)
  params: {iafb: {n_rays: 32}}
seeds: [1, 2, 3, 4, 5]
tables: [events, agents, encounters]
