# two_arm: a tabletop two-armed figure (a shopfront mannequin torso cut
# down to 60 cm), arms of 3D-printed PLA with 25 cm upper arms and 22 cm
# forearms. Nine standard servos on a Lynxmotion SSC-32U, wired by USB
# (/dev/ttyUSB0, FTDI) at 115200 baud; servo power from a 6 V 15 A supply on
# VS1 with the VS1=VS2 jumpers fitted. Channels:
#   0      waist yaw    Hitec HS-805BB (giant scale, 160 deg)
#   1-4    left arm     shoulder pitch HS-805BB, shoulder roll HS-645MG,
#                       elbow HS-645MG, wrist roll HS-225MG
#   16-19  right arm    the same on the second header bank
# SSC-32U positions are pulse widths in microseconds: 1500 us is centre and
# these servos move about 10 us per degree (2000 us over ~200 deg); the
# HS-805BB shoulders about 8 us per degree.
name: two_arm
description: 9-servo two-arm figure on a Lynxmotion SSC-32U (pulse widths in us)
rate_hz: 50

joints:
  - name: pedestal
    type: fixed
    offset: [0, 0.9, 0]
  - name: waist
    parent: pedestal
    offset: [0, 0.05, 0]
    axis: y
    limits: { min: -70, max: 70, vel: 90, acc: 400 }
  - name: l_shoulder_pitch
    parent: waist
    offset: [0.19, 0.42, 0]
    axis: x
    limits: { min: -120, max: 40, vel: 180, acc: 1200 }
  - name: l_shoulder_roll
    parent: l_shoulder_pitch
    offset: [0.03, 0, 0]
    axis: z
    limits: { min: -10, max: 90, vel: 180, acc: 1200 }
  - name: l_elbow
    parent: l_shoulder_roll
    offset: [0, -0.25, 0]
    axis: x
    limits: { min: -120, max: 0, vel: 240, acc: 1500 }
  - name: l_wrist
    parent: l_elbow
    offset: [0, -0.22, 0]
    axis: y
    limits: { min: -80, max: 80, vel: 300, acc: 2000 }
  - name: r_shoulder_pitch
    parent: waist
    offset: [-0.19, 0.42, 0]
    axis: x
    limits: { min: -120, max: 40, vel: 180, acc: 1200 }
  - name: r_shoulder_roll
    parent: r_shoulder_pitch
    offset: [-0.03, 0, 0]
    axis: z
    limits: { min: -90, max: 10, vel: 180, acc: 1200 }
  - name: r_elbow
    parent: r_shoulder_roll
    offset: [0, -0.25, 0]
    axis: x
    limits: { min: -120, max: 0, vel: 240, acc: 1500 }
  - name: r_wrist
    parent: r_elbow
    offset: [0, -0.22, 0]
    axis: y
    limits: { min: -80, max: 80, vel: 300, acc: 2000 }

retarget:
  joints:
    # The figure has no spine: the whole spine's turn (spine and chest
    # composed) lands on the waist servo.
    waist:            { bone: [spine, chest], component: twist, gain: 0.9 }
    l_shoulder_pitch: { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    l_shoulder_roll:  { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    l_elbow:          { bone: l_forearm, relative_to: l_upper_arm, component: twist }
    l_wrist:          { bone: l_hand, relative_to: l_upper_arm, component: twist }
    r_shoulder_pitch: { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    r_shoulder_roll:  { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    r_elbow:          { bone: r_forearm, relative_to: r_upper_arm, component: twist }
    r_wrist:          { bone: r_hand, relative_to: r_upper_arm, component: twist }

devices:
  - name: ssc
    driver: ssc32
    uri: serial:/dev/ttyUSB0?baud=115200

channels:
  # zero and min/max in microseconds; the device name may be left out when a
  # rig has one device.
  waist:            { channel: 0,  zero: 1500, units_per_deg: 10,  min: 700, max: 2300 }
  l_shoulder_pitch: { channel: 1,  zero: 1550, units_per_deg: -8,  min: 600, max: 2550 }
  l_shoulder_roll:  { channel: 2,  zero: 1000, units_per_deg: 10,  min: 850, max: 2000 }
  l_elbow:          { channel: 3,  zero: 2150, units_per_deg: 10,  min: 900, max: 2200 }
  l_wrist:          { channel: 4,  zero: 1500, units_per_deg: 10,  min: 650, max: 2350 }
  r_shoulder_pitch: { channel: 16, zero: 1450, units_per_deg: 8,   min: 350, max: 2450 }
  r_shoulder_roll:  { channel: 17, zero: 2000, units_per_deg: 10,  min: 1050, max: 2150 }
  r_elbow:          { channel: 18, zero: 850,  units_per_deg: -10, min: 800, max: 2100 }
  r_wrist:          { channel: 19, zero: 1500, units_per_deg: -10, min: 650, max: 2350 }

safety:
  soft_start_s: 3
  stop: ramp_to_rest
  watchdog_ms: 250
  on_fault: stop
