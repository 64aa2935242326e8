# humanoid: a 40 cm, 20-servo small humanoid in the style of the ROBOTIS
# OP / Bioloid premium frames, on Dynamixel X-series servos speaking Protocol
# 2.0: XM430-W350 in the legs (4.1 N·m stall at 12 V) and XL430-W250 in the
# arms and neck. All twenty share one TTL bus, daisy-chained in four
# branches from a U2D2 (USB, /dev/ttyUSB0) with a U2D2 power hub at 12 V 5 A:
#   IDs  1-6   left arm + neck branch: 1/2 shoulder pitch/roll L/R ... (see channels)
#   IDs  7-18  legs, hip yaw -> hip roll -> hip pitch -> knee -> ankle pitch -> ankle roll
#   IDs 19-20  neck pan, neck tilt
# Position units are the X-series' 4096 ticks per turn: 11.378 ticks/deg,
# 2048 at the horn's centre mark. Offsets are metres with the robot
# standing straight, facing +Z, its left at +X; the torso is the root.
name: humanoid
description: 20-DOF small humanoid on Dynamixel XM430/XL430 (Protocol 2.0)
rate_hz: 100         # 20 sync-write slots of 4 bytes at 1 Mbaud take ~1.3 ms

joints:
  - name: torso
    type: fixed
    offset: [0, 0.22, 0]       # hip height when standing
  - name: neck_pan
    parent: torso
    offset: [0, 0.13, 0]
    axis: y
    limits: { min: -90, max: 90, vel: 360, acc: 3000 }
  - name: neck_tilt
    parent: neck_pan
    offset: [0, 0.03, 0]
    axis: x
    limits: { min: -40, max: 45, vel: 360, acc: 3000 }
  - name: l_shoulder_pitch
    parent: torso
    offset: [0.082, 0.10, 0]
    axis: x
    limits: { min: -170, max: 90, vel: 360, acc: 3000 }
  - name: l_shoulder_roll
    parent: l_shoulder_pitch
    offset: [0.016, 0, 0]
    axis: z
    limits: { min: -20, max: 100, vel: 360, acc: 3000 }
  - name: l_elbow
    parent: l_shoulder_roll
    offset: [0, -0.06, 0.016]
    axis: x
    limits: { min: -130, max: 0, vel: 360, acc: 3000 }
  - name: r_shoulder_pitch
    parent: torso
    offset: [-0.082, 0.10, 0]
    axis: x
    limits: { min: -170, max: 90, vel: 360, acc: 3000 }
  - name: r_shoulder_roll
    parent: r_shoulder_pitch
    offset: [-0.016, 0, 0]
    axis: z
    limits: { min: -100, max: 20, vel: 360, acc: 3000 }
  - name: r_elbow
    parent: r_shoulder_roll
    offset: [0, -0.06, 0.016]
    axis: x
    limits: { min: -130, max: 0, vel: 360, acc: 3000 }
  # Legs: 240 deg/s is most of an XM430-W350's no-load speed at 12 V; the
  # 8000 deg/s^2 profile acceleration is what a bare leg's inertia allows
  # the motor (stall torque 4.1 N·m), and what planted-foot IK needs during
  # a walk (2000 made the feet drift 2-3 times more in tests/rig/test_rig_ik).
  - name: l_hip_yaw
    parent: torso
    offset: [0.037, -0.03, 0]
    axis: y
    limits: { min: -45, max: 45, vel: 240, acc: 8000 }
  - name: l_hip_roll
    parent: l_hip_yaw
    offset: [0, -0.03, 0]
    axis: z
    limits: { min: -25, max: 45, vel: 240, acc: 8000 }
  - name: l_hip_pitch
    parent: l_hip_roll
    offset: [0, 0, 0]
    axis: x
    limits: { min: -100, max: 30, vel: 240, acc: 8000 }
  - name: l_knee
    parent: l_hip_pitch
    offset: [0, -0.093, 0]
    axis: x
    limits: { min: 0, max: 130, vel: 240, acc: 8000 }
  - name: l_ankle_pitch
    parent: l_knee
    offset: [0, -0.093, 0]
    axis: x
    limits: { min: -60, max: 60, vel: 240, acc: 8000 }
  - name: l_ankle_roll
    parent: l_ankle_pitch
    offset: [0, 0, 0]
    axis: z
    limits: { min: -30, max: 30, vel: 240, acc: 8000 }
  - name: r_hip_yaw
    parent: torso
    offset: [-0.037, -0.03, 0]
    axis: y
    limits: { min: -45, max: 45, vel: 240, acc: 8000 }
  - name: r_hip_roll
    parent: r_hip_yaw
    offset: [0, -0.03, 0]
    axis: z
    limits: { min: -45, max: 25, vel: 240, acc: 8000 }
  - name: r_hip_pitch
    parent: r_hip_roll
    offset: [0, 0, 0]
    axis: x
    limits: { min: -100, max: 30, vel: 240, acc: 8000 }
  - name: r_knee
    parent: r_hip_pitch
    offset: [0, -0.093, 0]
    axis: x
    limits: { min: 0, max: 130, vel: 240, acc: 8000 }
  - name: r_ankle_pitch
    parent: r_knee
    offset: [0, -0.093, 0]
    axis: x
    limits: { min: -60, max: 60, vel: 240, acc: 8000 }
  - name: r_ankle_roll
    parent: r_ankle_pitch
    offset: [0, 0, 0]
    axis: z
    limits: { min: -30, max: 30, vel: 240, acc: 8000 }

retarget:
  joints:
    # The neck has no roll servo: pan and tilt are the first two angles of a
    # YXZ decomposition of the head relative to the chest.
    neck_pan:         { bone: head, relative_to: chest, component: "euler:YXZ:0" }
    neck_tilt:        { bone: head, relative_to: chest, component: "euler:YXZ:1" }
    # Shoulder pitch (X) then roll (Z): an XZY decomposition of the upper arm
    # relative to the chest (the clavicle's small motion is folded in).
    l_shoulder_pitch: { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    l_shoulder_roll:  { bone: l_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    l_elbow:          { bone: l_forearm, relative_to: l_upper_arm, component: twist }
    r_shoulder_pitch: { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:0" }
    r_shoulder_roll:  { bone: r_upper_arm, relative_to: chest, component: "euler:XZY:1" }
    r_elbow:          { bone: r_forearm, relative_to: r_upper_arm, component: twist }
    # Hip yaw (Y) -> roll (Z) -> pitch (X): a YZX decomposition of the thigh
    # relative to the hips. Yaw is damped: foot slip is the first failure of
    # a small humanoid copying a dancer.
    l_hip_yaw:        { bone: l_thigh, relative_to: hips, component: "euler:YZX:0", gain: 0.5 }
    l_hip_roll:       { bone: l_thigh, relative_to: hips, component: "euler:YZX:1" }
    l_hip_pitch:      { bone: l_thigh, relative_to: hips, component: "euler:YZX:2" }
    l_knee:           { bone: l_shin, relative_to: l_thigh, component: twist }
    l_ankle_pitch:    { bone: l_foot, relative_to: l_shin, component: "euler:XZY:0" }
    l_ankle_roll:     { bone: l_foot, relative_to: l_shin, component: "euler:XZY:1" }
    r_hip_yaw:        { bone: r_thigh, relative_to: hips, component: "euler:YZX:0", gain: 0.5 }
    r_hip_roll:       { bone: r_thigh, relative_to: hips, component: "euler:YZX:1" }
    r_hip_pitch:      { bone: r_thigh, relative_to: hips, component: "euler:YZX:2" }
    r_knee:           { bone: r_shin, relative_to: r_thigh, component: twist }
    r_ankle_pitch:    { bone: r_foot, relative_to: r_shin, component: "euler:XZY:0" }
    r_ankle_roll:     { bone: r_foot, relative_to: r_shin, component: "euler:XZY:1" }
  # The legs reach where the performer's ankles are (scaled by leg length)
  # and keep planted feet planted: hip roll, hip pitch and knee move the
  # ankle joint; hip yaw and the ankles keep their mapped angles.
  ik:
    - { chain: [l_hip_roll, l_hip_pitch, l_knee], effector: [0, -0.093, 0],
        target: l_foot, base: l_thigh, scale: auto, weight: 1 }
    - { chain: [r_hip_roll, r_hip_pitch, r_knee], effector: [0, -0.093, 0],
        target: r_foot, base: r_thigh, scale: auto, weight: 1 }

devices:
  - name: bus
    driver: dynamixel
    uri: serial:/dev/ttyUSB0?baud=1000000
    options:
      protocol: 2
      return_delay_us: 0     # set to 0 on every servo (factory 250 us)

channels:
  # channel = Dynamixel ID. units_per_deg = 4096 / 360 = 11.378; its sign is
  # the horn's direction as mounted (mirror-image servos on the right side).
  l_shoulder_pitch: { device: bus, channel: 1,  zero: 2048, units_per_deg: 11.378,  min: 0,    max: 4095 }
  r_shoulder_pitch: { device: bus, channel: 2,  zero: 2048, units_per_deg: -11.378, min: 0,    max: 4095 }
  l_shoulder_roll:  { device: bus, channel: 3,  zero: 2048, units_per_deg: 11.378,  min: 1700, max: 3300 }
  r_shoulder_roll:  { device: bus, channel: 4,  zero: 2048, units_per_deg: 11.378,  min: 800,  max: 2400 }
  l_elbow:          { device: bus, channel: 5,  zero: 2048, units_per_deg: -11.378, min: 2000, max: 3600 }
  r_elbow:          { device: bus, channel: 6,  zero: 2048, units_per_deg: 11.378,  min: 500,  max: 2100 }
  r_hip_yaw:        { device: bus, channel: 7,  zero: 2048, units_per_deg: 11.378,  min: 1500, max: 2600 }
  l_hip_yaw:        { device: bus, channel: 8,  zero: 2048, units_per_deg: 11.378,  min: 1500, max: 2600 }
  r_hip_roll:       { device: bus, channel: 9,  zero: 2048, units_per_deg: -11.378, min: 1700, max: 2600 }
  l_hip_roll:       { device: bus, channel: 10, zero: 2048, units_per_deg: -11.378, min: 1500, max: 2400 }
  r_hip_pitch:      { device: bus, channel: 11, zero: 2048, units_per_deg: 11.378,  min: 800,  max: 2450 }
  l_hip_pitch:      { device: bus, channel: 12, zero: 2048, units_per_deg: -11.378, min: 1650, max: 3300 }
  r_knee:           { device: bus, channel: 13, zero: 2048, units_per_deg: 11.378,  min: 2000, max: 3550 }
  l_knee:           { device: bus, channel: 14, zero: 2048, units_per_deg: -11.378, min: 550,  max: 2100 }
  r_ankle_pitch:    { device: bus, channel: 15, zero: 2048, units_per_deg: -11.378, min: 1300, max: 2800 }
  l_ankle_pitch:    { device: bus, channel: 16, zero: 2048, units_per_deg: 11.378,  min: 1300, max: 2800 }
  r_ankle_roll:     { device: bus, channel: 17, zero: 2048, units_per_deg: 11.378,  min: 1650, max: 2450 }
  l_ankle_roll:     { device: bus, channel: 18, zero: 2048, units_per_deg: 11.378,  min: 1650, max: 2450 }
  neck_pan:         { device: bus, channel: 19, zero: 2048, units_per_deg: 11.378,  min: 1000, max: 3100 }
  neck_tilt:        { device: bus, channel: 20, zero: 2048, units_per_deg: -11.378, min: 1500, max: 2550 }

safety:
  soft_start_s: 2
  stop: hold           # a humanoid that relaxes falls over
  watchdog_ms: 100
  on_fault: stop
  max_errors: 3
