# missions/paper-5uav.yaml flown beyond the paper: every UAV flies through its formation
# slot (within 1 m) instead of stopping there, and the planner chooses the common arrival
# time: 1.1 x the shortest one it can verify (docs/mission-format.md).
name: paper-5uav-pass
frame: enu
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
arrival_time: auto
arrival_slack: 1.1
via_mode: pass
via_tolerance: 1.0
limits: {vmax: 5.0, amax: 2.0}
paz: {diameter: 3.0, height: 3.0}
safe_distance: 1.0
geofence: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 30.0]}
planner: {strategy: tau-h, particles: 40, iterations: 150, seed: 1}
vehicles:
  - id: uav1
    start: [3.0, 4.0, 3.0]
    via: [[17.35, 11.76, 15.0]]   # slot 4 of the pentagon around M (radius 4 m)
    goal: [25.0, 27.0, 26.0]
  - id: uav2
    start: [27.0, 3.0, 2.0]
    via: [[11.2, 16.24, 15.0]]
    goal: [4.0, 26.0, 27.0]
  - id: uav3
    start: [28.0, 25.0, 3.0]
    via: [[12.65, 11.76, 15.0]]
    goal: [3.0, 6.0, 25.0]
  - id: uav4
    start: [5.0, 27.0, 4.0]
    via: [[18.8, 16.24, 15.0]]
    goal: [26.0, 5.0, 27.0]
  - id: uav5
    start: [15.0, 2.0, 3.0]
    via: [[15.0, 19.0, 15.0]]
    goal: [15.0, 28.0, 26.0]
