# The paper's R3 yaw in place (Figs. 4, 9): 4 turns at 120 deg/s in the fans' wind.
# Hover at the centre of the fan wind field with the cardboard plate while
# yawing at 120 deg/s for 4 revolutions; features (p, v, sin psi, cos psi) with
# length scales 5.0 and 0.5.
duration: 15.0                # s: 1 s hover, 1 s ramp up, 11 s at 120 deg/s, 1 s ramp down, 1 s hover
                              # (four turns: each ramp adds half its length at full rate)
plant: rotors
strategy: fl+issgpr
trajectory:
  kind: yaw_in_place
  start: [0.0, 0.0, 1.5, 0.0]
  at: 1.0
  ramp: 1.0
  yaw_rate_deg_s: 120.0
  turns: 4.0
wind:
  model: fans
  centre: [0.0, 0.0, 1.5]
vehicle:
  thrust_error: 0.03
learner:
  features: pv_yaw
  length_scale_pv: 5.0
  length_scale_yaw: 0.5
control:
  tau_u: 10.0                 # 1/s: the paper flew R3 with the thrust delay model, tau_u = 10 ("for the remaining hardware experiments")
sensors:                      # motion capture as the paper's lab had it: millimetres in position,
  position_noise: 0.001       # m, 1-sigma per axis (marker noise in flight; static mocap is ~0.1-0.5 mm)
  velocity_source: differentiated   # the ground station differences positions ...
  velocity_cutoff_hz: 20.0    # ... and low-passes them (first order, 20 Hz)
