name: t
rate_hz: .nan
joints:
  - {name: a, axis: [1e999, 0, 0], limits: {min: -.inf, max: .inf}}
