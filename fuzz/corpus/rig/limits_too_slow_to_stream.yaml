name: slow
rate_hz: 0.02
joints:
  - {name: a, axis: y, limits: {min: -90, max: 90, vel: 1e-9, acc: 1e-300, track: 1e-300}}
  - {name: b, parent: a, axis: y, limits: {min: -360, max: 360, vel: 1}}
devices:
  - {name: d, driver: cia402, uri: 'can:can0'}
channels:
  a: {device: d, channel: 0, zero: 0, units_per_deg: 1, min: -100, max: 100, park: 1e308}
safety:
  error_window_s: 1
  error_rate: 1e-300
  tracking_s: 0
