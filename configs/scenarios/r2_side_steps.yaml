# The paper's R2 flight (Fig. 3): ten 3 m sideways steps with a thrust lag.
# Ten 3 m sideways steps, y = 0, 3, 0, 3, ..., each held 4 s, on the idealised
# plant with a thrust lag of tau = 10 1/s. `quadfl experiment r2` flies it with
# tau_u = null, 5, 10 and 20.
duration: 41.5
plant: ideal
controller: fl
trajectory:
  kind: side_steps
  start: [0.0, 0.0, 0.0, 0.0]
  target: [0.0, 3.0, 0.0, 0.0]
  at: 1.0
  count: 10
  period: 4.0
ideal:
  tau: 10.0                   # 1/s, plant thrust lag
control:
  tau_u: null                 # the law without a delay model
