# Hover in the fans' steady wind, L1 compensating: the link sweep's second flight.
# At the centre of the fan wind field (no turbulence), the L1 estimate
# compensating the push.
duration: 8.0
plant: ideal
strategy: fl+l1
trajectory:
  kind: hover
  start: [0.0, 0.0, 1.5, 0.0]
wind:
  model: fans
  centre: [0.0, 0.0, 1.5]
  turbulence: 0.0
