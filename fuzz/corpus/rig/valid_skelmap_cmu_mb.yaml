# CMU Graphics Lab mocap as converted for MotionBuilder (the "cgspeed" /
# creativeinquiry *-mb.bvh and assimp 01_01.bvh naming): LHipJoint and
# LowerBack stubs, Spine/Spine1, Neck/Neck1, LeftShoulder is the clavicle.
# tendon's own demo clip (tools/gen_clip.c) uses this naming too.
name: cmu_mb
description: CMU mocap, MotionBuilder-style names (Hips, LeftUpLeg, LeftArm, Spine1, Neck1)
# Names only this convention has; they break ties with the Mixamo-like map.
detect: [LHipJoint, RHipJoint, LowerBack, Neck1, LeftFingerBase]
bones:
  hips: Hips
  spine: [LowerBack, Spine]
  chest: Spine1
  neck: Neck
  head: Head
  l_clavicle: LeftShoulder
  l_upper_arm: LeftArm
  l_forearm: LeftForeArm
  l_hand: LeftHand
  l_thigh: LeftUpLeg
  l_shin: LeftLeg
  l_foot: LeftFoot
  l_toe: LeftToeBase
  r_clavicle: RightShoulder
  r_upper_arm: RightArm
  r_forearm: RightForeArm
  r_hand: RightHand
  r_thigh: RightUpLeg
  r_shin: RightLeg
  r_foot: RightFoot
  r_toe: RightToeBase
