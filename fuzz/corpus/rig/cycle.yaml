name: t
joints:
  - {name: r, axis: y, limits: {min: -1, max: 1}}
  - {name: a, parent: b, axis: y, limits: {min: -1, max: 1}}
  - {name: b, parent: a, axis: y, limits: {min: -1, max: 1}}
