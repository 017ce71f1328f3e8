# A 3 m x 1.5 m figure-eight (lemniscate), 2 m/s peak, twice round, ideal plant.
# Gerono's lemniscate (offboard/shapes.py) centred on start at 1.5 m, entered from
# hover and left back to hover there with the weave's smooth time warp.
duration: auto                # s: the trajectory's end, 16.33 s (1 s hover, 2 laps of 6.66 s, 2 s the ramps lose), + settle_s: 19.33 s
plant: ideal
trajectory:
  kind: lemniscate
  start: [0.0, 0.0, 1.5, 0.0]
  a: 1.5                      # m, half-width along x
  b: 0.75                     # m, half-width of each lobe along y
  peak_speed: 2.0             # m/s, crossing the centre at full rate
  laps: 2
  at: 1.0
  ramp: 2.0
