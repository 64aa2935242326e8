name: t
joints:
  - {name: a, axis: y, limits: {min: -1, max: 1}}
  - {name: b, parent: a, axis: x, limits: {min: -1, max: 1}}
devices:
  - {name: d, driver: ssc32, uri: sim}
channels:
  a: {channel: 0, zero: 1500, units_per_deg: 10, min: 500, max: 2500}
  b: {channel: 0, zero: 1500, units_per_deg: 10, min: 500, max: 2500}
