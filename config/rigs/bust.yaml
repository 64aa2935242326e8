# bust: an upper-body animatronic bust, about 45 cm tall from the base plate to
# the top of the head, shoulder width 32 cm. Eleven hobby servos on a Pololu
# Mini Maestro 12 (USB, /dev/ttyACM0 = its Command Port):
#   ch 0  waist yaw        DS3218 (20 kg·cm, 270 deg) in the base, turning the torso
#   ch 1  torso lean       DS3218, pitches the torso forward/back on a pillow block
#   ch 2  neck pan         MG996R, 180 deg
#   ch 3  neck tilt        MG996R, on a 2:1 linkage (half the travel, twice the torque)
#   ch 4  neck roll        MG90S micro
#   ch 5/8  shoulder pitch MG996R, arm forward/back
#   ch 6/9  shoulder roll  MG996R, arm out to the side
#   ch 7/10 elbow          MG90S micro, forearm bends forward
# Wiring: servo power from a separate 6 V 10 A supply into the Maestro's servo
# power rail (the VSRV=VIN jumper removed); USB powers the logic only.
# Maestro units are quarter-microseconds: 6000 = 1500 us is centre. A 180 deg
# servo moves about 11 us/deg = 44 units/deg, a 270 deg one about 30.
# Frame: Y up, Z forward (the bust faces +Z), X to the bust's left.
name: bust
description: 11-servo upper-body bust on a Pololu Mini Maestro 12
rate_hz: 50          # hobby PWM servos refresh every 20 ms

joints:
  - name: base
    type: fixed
  - name: waist
    parent: base
    offset: [0, 0.08, 0]
    axis: y
    limits: { min: -60, max: 60, vel: 120, acc: 600 }
  - name: torso_lean
    parent: waist
    offset: [0, 0.06, 0]
    axis: x
    limits: { min: -15, max: 25, vel: 60, acc: 300 }
  - name: neck_pan
    parent: torso_lean
    offset: [0, 0.24, 0.01]
    axis: y
    limits: { min: -70, max: 70, vel: 300, acc: 2000 }
  - name: neck_tilt
    parent: neck_pan
    offset: [0, 0.03, 0]
    axis: x
    limits: { min: -30, max: 35, vel: 200, acc: 1500 }
  - name: neck_roll
    parent: neck_tilt
    offset: [0, 0.03, 0]
    axis: z
    limits: { min: -25, max: 25, vel: 200, acc: 1500 }
  - name: l_shoulder_pitch
    parent: torso_lean
    offset: [0.16, 0.20, 0]
    axis: x
    limits: { min: -90, max: 45, vel: 250, acc: 1500 }
  - name: l_shoulder_roll
    parent: l_shoulder_pitch
    offset: [0.02, 0, 0]
    axis: z
    limits: { min: -5, max: 80, vel: 250, acc: 1500 }
  - name: l_elbow
    parent: l_shoulder_roll
    offset: [0, -0.20, 0]
    axis: x
    limits: { min: -100, max: 0, vel: 300, acc: 2000 }
  - name: r_shoulder_pitch
    parent: torso_lean
    offset: [-0.16, 0.20, 0]
    axis: x
    limits: { min: -90, max: 45, vel: 250, acc: 1500 }
  - name: r_shoulder_roll
    parent: r_shoulder_pitch
    offset: [-0.02, 0, 0]
    axis: z
    limits: { min: -80, max: 5, vel: 250, acc: 1500 }
  - name: r_elbow
    parent: r_shoulder_roll
    offset: [0, -0.20, 0]
    axis: x
    limits: { min: -100, max: 0, vel: 300, acc: 2000 }

retarget:
  joints:
    # Twist of the chest about the vertical, relative to the hips: the
    # performer's whole spine turn lands on the one waist servo.
    waist:      { bone: chest, relative_to: hips, component: twist }
    torso_lean: { bone: chest, relative_to: hips, component: "euler:YXZ:1", gain: 0.8 }
    # The neck servos form a pan -> tilt -> roll chain (Y, then X, then Z), so
    # they take the three angles of one YXZ decomposition of the head
    # relative to the chest.
    neck_pan:   { bone: head, relative_to: chest, component: "euler:YXZ:0" }
    neck_tilt:  { bone: head, relative_to: chest, component: "euler:YXZ:1" }
    neck_roll:  { bone: head, relative_to: chest, component: "euler:YXZ:2" }
    l_shoulder_pitch: { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    l_shoulder_roll:  { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    l_elbow:    { bone: l_forearm, relative_to: l_upper_arm, component: twist }
    r_shoulder_pitch: { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    r_shoulder_roll:  { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    r_elbow:    { bone: r_forearm, relative_to: r_upper_arm, component: twist }

devices:
  - name: maestro
    driver: maestro
    uri: serial:/dev/ttyACM0
    options:
      model: mini12        # 12 outputs: the driver refuses channels above 11
      protocol: compact    # over the USB Command Port; use 'pololu' with device: N on a shared TTL line

channels:
  # zero = quarter-microseconds at the joint's 0 deg; sign of units_per_deg
  # follows how each servo is mounted.
  waist:            { device: maestro, channel: 0, zero: 6000, units_per_deg: 30, min: 3968, max: 8000 }
  torso_lean:       { device: maestro, channel: 1, zero: 5900, units_per_deg: -30, min: 4800, max: 6600 }
  neck_pan:         { device: maestro, channel: 2, zero: 6000, units_per_deg: 28, min: 3968, max: 8000 }
  neck_tilt:        { device: maestro, channel: 3, zero: 6100, units_per_deg: 52, min: 4400, max: 8000 }
  neck_roll:        { device: maestro, channel: 4, zero: 6000, units_per_deg: 44, min: 4800, max: 7200 }
  l_shoulder_pitch: { device: maestro, channel: 5, zero: 6400, units_per_deg: -22, min: 4800, max: 8400 }
  l_shoulder_roll:  { device: maestro, channel: 6, zero: 4200, units_per_deg: 44, min: 3968, max: 8000 }
  l_elbow:          { device: maestro, channel: 7, zero: 7800, units_per_deg: 38, min: 3968, max: 8000 }
  r_shoulder_pitch: { device: maestro, channel: 8, zero: 5600, units_per_deg: 22, min: 3600, max: 7200 }
  r_shoulder_roll:  { device: maestro, channel: 9, zero: 7700, units_per_deg: 44, min: 3968, max: 8000 }
  r_elbow:          { device: maestro, channel: 10, zero: 4200, units_per_deg: -38, min: 3968, max: 8000 }

safety:
  soft_start_s: 3          # the bust starts slumped; come up slowly
  stop: ramp_to_rest
  watchdog_ms: 200         # the Maestro's own serial timeout is set to 500 ms
  on_fault: stop
