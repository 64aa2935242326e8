# so_arm: a desktop right arm puppet built from the parts of a LeRobot
# SO-100 arm (3D-printed links, 42 cm reach), mounted on a shoulder plate so
# it hangs and moves like the performer's right arm. Five Feetech STS3215
# bus servos (7.4 V, 19.5 kg·cm) on one half-duplex TTL bus through the
# Waveshare bus servo adapter (USB CH343, /dev/ttyUSB0) at 1 Mbaud, powered
# from a 7.4 V 5 A supply:
#   ID 1  shoulder pitch  arm forward/back (X)
#   ID 2  shoulder roll   arm out to the side (Z)
#   ID 3  elbow           forearm bends forward (X)
#   ID 4  wrist pitch     hand up/down (X)
#   ID 5  wrist roll      turns the hand about the forearm (Y)
# The SO-100's gripper servo (ID 6) stays open and is not on the rig: mocap
# has no finger data worth following.
# STS3215 positions are 4096 steps per turn: 11.378 steps/deg, 2048 at the
# horn's centre mark (set with the Feetech tool at assembly, like LeRobot's
# calibration). The arm's rest pose (hanging straight down) is 0 deg on
# every joint. Frame: Y up, Z forward, X to the puppet's left; the shoulder
# plate is the root.
name: so_arm
description: 5-DOF right arm on Feetech STS3215 bus servos (SO-100 parts)
rate_hz: 100         # 5 sync-write slots at 1 Mbaud take well under 1 ms

joints:
  - name: shoulder_plate
    type: fixed
  # 180 deg/s and 1500 deg/s^2: well inside an STS3215's ~270 deg/s no-load
  # speed at 7.4 V, with the whole arm's inertia on the shoulder.
  - name: shoulder_pitch
    parent: shoulder_plate
    offset: [-0.03, 0, 0]
    axis: x
    limits: { min: -60, max: 170, vel: 180, acc: 1500 }   # raising the arm forward is +
  - name: shoulder_roll
    parent: shoulder_pitch
    offset: [-0.02, 0, 0]
    axis: z
    limits: { min: -100, max: 10, vel: 180, acc: 1500 }
  - name: elbow
    parent: shoulder_roll
    offset: [0, -0.116, 0.028]
    axis: x
    limits: { min: -135, max: 0, vel: 240, acc: 2000 }
  - name: wrist_pitch
    parent: elbow
    offset: [0, -0.135, 0]
    axis: x
    limits: { min: -90, max: 90, vel: 300, acc: 3000 }
  - name: wrist_roll
    parent: wrist_pitch
    offset: [0, -0.06, 0]
    axis: y
    limits: { min: -120, max: 120, vel: 300, acc: 3000 }

retarget:
  joints:
    # Shoulder pitch (X) then roll (Z): an XZY decomposition of the upper arm
    # relative to the chest, as on the humanoid (the clavicle is folded in).
    shoulder_pitch: { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    shoulder_roll:  { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    elbow:          { bone: r_forearm, relative_to: r_upper_arm, component: twist }
    # The wrist is pitch (X) then roll about the hand (Y): an XYZ
    # decomposition of the hand relative to the forearm.
    wrist_pitch:    { bone: r_hand, relative_to: r_forearm, component: "euler:XYZ:0" }
    wrist_roll:     { bone: r_hand, relative_to: r_forearm, component: "euler:XYZ:1" }

devices:
  - name: arm
    driver: feetech
    uri: serial:/dev/ttyUSB0?baud=1000000
    options:
      family: sts            # STS3215: SMS/STS register map, little-endian positions

channels:
  # channel = servo ID; the sign of units_per_deg is the horn's direction as
  # mounted. min/max keep the printed links off each other.
  shoulder_pitch: { device: arm, channel: 1, zero: 2048, units_per_deg: -11.378, min: 50,   max: 2800 }
  shoulder_roll:  { device: arm, channel: 2, zero: 2048, units_per_deg: 11.378,  min: 900,  max: 2200 }
  elbow:          { device: arm, channel: 3, zero: 2048, units_per_deg: 11.378,  min: 500,  max: 2100 }
  wrist_pitch:    { device: arm, channel: 4, zero: 2048, units_per_deg: 11.378,  min: 1000, max: 3100 }
  wrist_roll:     { device: arm, channel: 5, zero: 2048, units_per_deg: 11.378,  min: 650,  max: 3450 }

safety:
  soft_start_s: 2
  stop: ramp_to_rest     # hanging straight down is where the arm rests unpowered
  watchdog_ms: 100
  on_fault: stop
  max_errors: 3
