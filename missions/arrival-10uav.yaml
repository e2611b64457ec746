# Simultaneous arrival: ten UAVs parked on two rows at the south edge take off together
# and arrive at the same instant on a ring of radius 7 m around (15, 20) at 20 m
# altitude; the goal assignment is scrambled so that many paths cross.
name: arrival-10uav
frame: enu
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
arrival_time: 30.0
limits: {vmax: 5.0, amax: 2.0}
paz: {diameter: 3.0, height: 3.0}
safe_distance: 1.0
geofence: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 30.0]}
planner: {strategy: tau-h, particles: 40, iterations: 150, seed: 1}
vehicles:
  - {id: uav01, start: [3.000, 3.000, 2.000], goal: [12.837, 13.343, 20.000]}
  - {id: uav02, start: [9.000, 3.000, 2.000], goal: [17.163, 26.657, 20.000]}
  - {id: uav03, start: [15.000, 3.000, 2.000], goal: [20.663, 15.886, 20.000]}
  - {id: uav04, start: [21.000, 3.000, 2.000], goal: [9.337, 24.114, 20.000]}
  - {id: uav05, start: [27.000, 3.000, 2.000], goal: [22.000, 20.000, 20.000]}
  - {id: uav06, start: [3.000, 7.000, 2.000], goal: [8.000, 20.000, 20.000]}
  - {id: uav07, start: [9.000, 7.000, 2.000], goal: [20.663, 24.114, 20.000]}
  - {id: uav08, start: [15.000, 7.000, 2.000], goal: [17.163, 13.343, 20.000]}
  - {id: uav09, start: [21.000, 7.000, 2.000], goal: [12.837, 26.657, 20.000]}
  - {id: uav10, start: [27.000, 7.000, 2.000], goal: [9.337, 15.886, 20.000]}
