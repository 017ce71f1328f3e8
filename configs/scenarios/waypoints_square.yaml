# A 2 m minimum-snap square at 1.5 m, a yaw quarter turn at each corner.
duration: 24.0                # s: the plan ends at 20.7 s at these limits; then 3.3 s at rest
plant: ideal
trajectory:
  kind: waypoints
  start: [0.0, 0.0, 1.5, 0.0]
  waypoints:                  # x, y, z (m), yaw (rad); each yaw turn the short way
    - [2.0, 0.0, 1.5, 1.5708]
    - [2.0, 2.0, 1.5, 3.1416]
    - [0.0, 2.0, 1.5, -1.5708] # from pi to -pi/2: +pi/2 across +-pi
    - [0.0, 0.0, 1.5, 0.0]
  max_speed: 1.0
  max_accel: 1.0
  stop_at_waypoints: true     # at rest at each corner: straight edges, a yaw turn on each
