# head: a life-size animatronic head and neck (no jaw), foam latex skin over
# a 3D-printed skull, 26 cm from the neck base to the crown. Five Hiwonder
# LX-16A bus servos on one half-duplex TTL line through the Hiwonder
# BusLinker board (USB CH340, /dev/ttyUSB0) at the servos' fixed 115200
# baud, powered at 7.4 V from a 2S pack:
#   ID 1  neck lean  lower neck, pitches the whole neck forward/back
#   ID 2  neck pan   turns the head (Y)
#   ID 3  neck tilt  nods the head (X)
#   ID 4  neck roll  tilts it towards a shoulder (Z)
#   ID 5  eyebrows   a brow bar on a lever, driven from the head's pitch
# LX-16A positions are 0..1000 over 240 degrees (0.24 deg per unit, 4.1667
# units per degree), 500 at the centre.
name: head
description: 5-servo head and neck on Hiwonder LX-16A bus servos
rate_hz: 40          # 5 move commands of 10 bytes at 115200 baud take 4.3 ms; the servos interpolate over 25 ms

joints:
  - name: neck_base
    type: fixed
  - name: neck_lean
    parent: neck_base
    offset: [0, 0.04, 0]
    axis: x
    limits: { min: -20, max: 25, vel: 90, acc: 500 }
  - name: neck_pan
    parent: neck_lean
    offset: [0, 0.09, 0]
    axis: y
    limits: { min: -80, max: 80, vel: 240, acc: 1500 }
  - name: neck_tilt
    parent: neck_pan
    offset: [0, 0.02, 0]
    axis: x
    limits: { min: -35, max: 40, vel: 200, acc: 1500 }
  - name: neck_roll
    parent: neck_tilt
    offset: [0, 0.02, 0]
    axis: z
    limits: { min: -30, max: 30, vel: 200, acc: 1500 }
  - name: brows
    parent: neck_roll
    offset: [0, 0.10, 0.09]
    axis: x
    limits: { min: -15, max: 15, vel: 300, acc: 3000 }

retarget:
  joints:
    neck_lean: { bone: neck, relative_to: chest, component: "euler:YXZ:1" }
    # Pan -> tilt -> roll is the YXZ decomposition of the head relative to
    # the lower neck, so the lean and the tilt do not count the same nod.
    neck_pan:  { bone: head, relative_to: neck, component: "euler:YXZ:0" }
    neck_tilt: { bone: head, relative_to: neck, component: "euler:YXZ:1" }
    neck_roll: { bone: head, relative_to: neck, component: "euler:YXZ:2" }
    # Raise the brows as the head lifts: a little of the head's pitch.
    brows:     { bone: head, relative_to: chest, component: "euler:YXZ:1", gain: -0.3 }

devices:
  - name: buslinker
    driver: lx16a
    uri: serial:/dev/ttyUSB0?baud=115200

channels:
  neck_lean: { device: buslinker, channel: 1, zero: 500, units_per_deg: 4.1667,  min: 380, max: 620 }
  neck_pan:  { device: buslinker, channel: 2, zero: 500, units_per_deg: -4.1667, min: 160, max: 840 }
  neck_tilt: { device: buslinker, channel: 3, zero: 510, units_per_deg: 4.1667,  min: 350, max: 690 }
  neck_roll: { device: buslinker, channel: 4, zero: 500, units_per_deg: 4.1667,  min: 370, max: 630 }
  brows:     { device: buslinker, channel: 5, zero: 500, units_per_deg: 4.1667,  min: 430, max: 570 }

safety:
  soft_start_s: 1.5
  stop: ramp_to_rest
  watchdog_ms: 300
  on_fault: disable
