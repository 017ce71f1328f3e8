# The paper's R3 weave (Figs. 6-8): a 3D weave through the fans' wind, rotor plant.
# The 3D weave through the fan wind field with the cardboard plate, entered
# smoothly from hover at the centre; the rotor plant with a thrust coefficient
# a few percent off. `quadfl experiment r3-weave` flies it per strategy, three
# trials of three circuits.
duration: 19.0                # s: 1 s hover, 2 s entry, 3 circuits of 5.24 s
plant: rotors
strategy: fl+issgpr
trajectory:
  kind: weave
  start: [0.0, 0.0, 1.5, 0.0]
  at: 1.0
  ramp: 2.0
wind:
  model: fans
  centre: [0.0, 0.0, 1.5]
vehicle:
  thrust_error: 0.03
learner:
  features: pv
  length_scale_pv: 1.0
control:
  tau_u: 10.0                 # 1/s: the paper flew R3 with the thrust delay model, tau_u = 10 ("for the remaining hardware experiments")
sensors:                      # motion capture as the paper's lab had it: millimetres in position,
  position_noise: 0.001       # m, 1-sigma per axis (marker noise in flight; static mocap is ~0.1-0.5 mm)
  velocity_source: differentiated   # the ground station differences positions ...
  velocity_cutoff_hz: 20.0    # ... and low-passes them (first order, 20 Hz)
