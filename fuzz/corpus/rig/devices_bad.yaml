name: t
joints:
  - {name: a, axis: y, limits: {min: -1, max: 1}}
devices:
  - {name: d, driver: maestor, uri: "tcp:host:99999"}
  - {name: d, driver: lx16a, uri: "usb:zz:1"}
channels:
  a: {device: d, channel: 1, zero: 5, units_per_deg: 0, min: 9, max: 1}
