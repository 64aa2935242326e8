name: t
joints:
  - {name: a, axis: y, limits: {min: -10, max: 10}}
