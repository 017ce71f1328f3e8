# The paper's R1 step (Fig. 2): a 3 m step along y with a yaw step, ideal plant.
# A simultaneous 3 m position step along y and a yaw step of pi - 0.01, on the
# idealised plant of eq. sys2 without thrust lag, the law without a delay
# model, as in the paper's simulation.
duration: 7.0                 # s
plant: ideal                  # ideal (eq. sys2) | rotors
controller: fl
trajectory:
  kind: step                  # hover | step | side_steps | weave | yaw_in_place
  start: [0.0, 0.0, 0.0, 0.0] # x, y, z (m, world ENU), yaw (rad)
  target: [0.0, 3.0, 0.0, 3.1316]
  at: 1.0                     # s, when the step happens
link:
  uplink_latency_ms: 10
  downlink_latency_ms: 10
