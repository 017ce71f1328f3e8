# Landed and disarmed, commanded from a ground station (MAVSDK, MAVProxy, QGC).
# Issue 13: the reference comes from the ground station on quadfl fly gcs_session --gcs ENDPOINT:
# arm, take off, offboard setpoints, missions, land. Runs until the front end is stopped (Ctrl-C leaves
# complete logs) or --duration ends it; in lockstep with a ground station it is paced at --speed 1.
duration: 86400.0             # s: a day, in effect until stopped
plant: ideal
trajectory:
  kind: commanded
  start: [0.0, 0.0, 0.0, 0.0] # x, y (m), yaw (rad) where it rests; z is the floor's rest height
floor:
  enabled: true
lifecycle:
  start: landed
link:
  uplink_latency_ms: 10
  downlink_latency_ms: 10
