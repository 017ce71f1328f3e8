# A 14 s Lissajous path flown from a CSV of 50 Hz samples, rounded to mm.
duration: 17.0                # s: the samples end at 15.0 s (at + 14 s); then 2 s at rest
plant: ideal
trajectory:
  kind: samples
  start: [0.0, 0.0, 1.5, 0.0] # the first sample
  file: ../trajectories/lissajous_samples.csv   # relative to this file: t,x,y,z,yaw (one yaw turn, across +-pi)
  smoothing: 0.5              # s: the mm rounding is noise four derivatives down (0.5 s keeps the path within 1 mm)
