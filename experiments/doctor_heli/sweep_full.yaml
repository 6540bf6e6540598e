# The Doctor-heli study's full design as an airspace sweep (written by
# `python experiments/doctor_heli/study.py --estimate`; edit FULL there).
#   airspace sweep experiments/doctor_heli/sweep_full.yaml --workers 2
#   airspace sweep experiments/doctor_heli/sweep_full.yaml --scheduler tcp://host:8786
#   python experiments/doctor_heli/study.py --full   # same runs, then the tables
name: doctor_heli
scenarios:
  city:
    path: ../../worlds/doctor_heli_city.yaml
    set:
    - missions.bases.0.aircraft=2
    - missions.bases.1.aircraft=2
    - 'missions.bases.2={helipad: Hospital C helipad, aircraft: 2}'
  helsinki:
    path: ../../worlds/doctor_heli_helsinki.yaml
    set:
    - missions.bases.0.aircraft=3
    - 'missions.bases.1={helipad: Toolo, aircraft: 3}'
set:
- missions.liftoff_delay_s=60
- missions.on_scene_s=60
- missions.handover_s=30
- missions.dispatch_rate_per_h=45
- run.record_every_s=5
- run.duration_s=1200.0
grid:
  density:
    '0':
    - fleets.1.count=0
    - fleets.2.count=0
    - missions.loops.0.count=0
    '150':
    - fleets.1.count=30
    - fleets.2.count=105
    - missions.loops.0.count=15
    '500':
    - fleets.1.count=100
    - fleets.2.count=350
    - missions.loops.0.count=50
  plugin:
    none:
    - fleets.0.guidance=none
    - fleets.1.guidance=none
    - fleets.3.guidance=none
    tcas:
    - fleets.0.guidance=tcas
    - fleets.1.guidance=tcas
    - fleets.3.guidance=tcas
    mvp:
    - fleets.0.guidance=mvp
    - fleets.1.guidance=mvp
    - fleets.3.guidance=mvp
seeds:
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
- 10
- 11
- 12
tables:
- events
- agents
- encounters
- missions
notes:
  cpu_hours: 5.5
  cpu_hours_from_pilot_runs: 3.25
  runs: 216
  dispatches_per_cell:
    city: 187
    helsinki: 187
  measured: '18 runs of 120 s (one per cell, seed 1) on 2 CPUs shared with other work, 2026-12-17: 181
    CPU s (2485 s of wall time under that load); each run''s stepping share scaled to the duration, times
    the seeds'
