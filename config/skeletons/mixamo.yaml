# Mixamo-like rigs (Adobe Mixamo exports, and the Meta/FAIR Animated Drawings
# fair1 files and Rokoko Studio exports that follow it): Hips -> Spine ->
# Spine1 -> Spine2 (-> Spine3 in fair1) -> Neck -> Head; LeftShoulder is the
# clavicle; LeftUpLeg/LeftLeg/LeftFoot/LeftToeBase. The chest is the top of
# the spine, the bone the shoulders hang from. "mixamorig:Hips" style
# prefixed names match too (the loader ignores a "prefix:").
name: mixamo
description: Mixamo-like names (Spine1..Spine3, LeftArm, LeftUpLeg), fair1, Rokoko
detect: [Spine2, Spine3, LeftHandThumb1, RightHandThumb1, LeftHandIndex1]
bones:
  hips: Hips
  spine: Spine
  chest: [Spine3, Spine2]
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
