# Antipodal swap: eight UAVs evenly spaced on a circle of radius 12 m around (15, 15)
# at 10 m altitude each fly to the opposite point of the circle. Every straight path
# crosses the centre at the same moment, and each antipodal pair meets head-on.
name: swap-8uav
frame: enu
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
arrival_time: 30.0
limits: {vmax: 5.0, amax: 2.0}
paz: {diameter: 3.0, height: 3.0}
safe_distance: 1.0
geofence: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 30.0]}
planner: {strategy: tau-h, particles: 40, iterations: 150, seed: 1}
vehicles:
  - {id: uav1, start: [26.087, 19.592, 10.000], goal: [3.913, 10.408, 10.000]}
  - {id: uav2, start: [19.592, 26.087, 10.000], goal: [10.408, 3.913, 10.000]}
  - {id: uav3, start: [10.408, 26.087, 10.000], goal: [19.592, 3.913, 10.000]}
  - {id: uav4, start: [3.913, 19.592, 10.000], goal: [26.087, 10.408, 10.000]}
  - {id: uav5, start: [3.913, 10.408, 10.000], goal: [26.087, 19.592, 10.000]}
  - {id: uav6, start: [10.408, 3.913, 10.000], goal: [19.592, 26.087, 10.000]}
  - {id: uav7, start: [19.592, 3.913, 10.000], goal: [10.408, 26.087, 10.000]}
  - {id: uav8, start: [26.087, 10.408, 10.000], goal: [3.913, 19.592, 10.000]}
