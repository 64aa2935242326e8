name: fault_keys
rate_hz: 50
joints:
  - name: base
    type: fixed
  - name: neck
    parent: base
    axis: y
    limits: {min: -30, max: 30, vel: 120, acc: 600, track: 8}
  - name: tilt
    parent: neck
    axis: x
    limits: {min: -20, max: 20}
    rest: 5
devices:
  - {name: dev, driver: maestro, uri: 'serial:/dev/ttyACM0?parity=even&stop=2&latency_ms=2'}
  - {name: bridge, driver: lx16a, uri: 'null:?baud=115200'}
channels:
  neck: {device: dev, channel: 0, zero: 6000, units_per_deg: 40, min: 3968, max: 8000, park: 6400}
  tilt: {device: bridge, channel: 1, zero: 500, units_per_deg: -4.1667, min: 0, max: 1000}
safety:
  max_errors: 3
  tracking_deg: 25
  tracking_s: 0.3
  park_s: 1
  error_rate: 0.1
  error_window_s: 2
