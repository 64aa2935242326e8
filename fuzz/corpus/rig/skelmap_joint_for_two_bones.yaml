# CMU Graphk/Neck1,es this naming too.
name: cmpJoint, RHipJoint, LowerBack, Neck1, LeftFingerBase]
bones:
  hips: Hips
  spine: [LowerBack, Spine]
  chest: Spine1
  neck: Neck
  head: Head
  l_clavicle: LeftShorlder
  l_upper_arm: LeftArm
  l_forearm: LeftForeArm
  l_hand: LeftArm
  r_hand: RightHand
  r_thigh: RightUpLeg
  r_shin: RightLeg
  r_foot: RightFoot
  r_toe: RightToeBase
