waypoints:
  waypoint0:
    pose: [1.221, 1.84, 0]
    orientation: [1, 0, 0, 0]
  waypoint1:
    pose: [0.472, 1.424, 0]
    orientation: [0.7071068, 0, 0, 0.7071068]
  waypoint2:
    pose: [-1.665, 1.022, 0]
    orientation: [6.123234e-17, 0, 0, 1]
  waypoint3:
    pose: [1.016, 1.407, 0]
    orientation: [0.7071068, 0, 0, -0.7071068]
  waypoint4:
    pose: [-0.717, -1.331, 0]
    orientation: [1, 0, 0, 0]
  waypoint5:
    pose: [-1.145, -1.617, 0]
    orientation: [0.7071068, 0, 0, 0.7071068]
  waypoint6:
    pose: [-1.483, -0.394, 0]
    orientation: [6.123234e-17, 0, 0, 1]
  waypoint7:
    pose: [0.191, 2.082, 0]
    orientation: [0.7071068, 0, 0, -0.7071068]
