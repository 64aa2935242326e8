# Biovision-style 21-joint skeletons (assimp Boxing_Toes.bvh and many
# older BVH libraries): Hips -> Ab -> Chest -> Neck -> Head, LeftCollar ->
# LeftShoulder (upper arm) -> LeftElbow -> LeftWrist, LeftHip (thigh) ->
# LeftKnee -> LeftAnkle -> LeftToes.
name: biovision
description: Biovision 21-joint names (Hips, Ab, Chest, LeftCollar, LeftHip, LeftToes)
detect: [Ab, LeftToes, RightToes]
bones:
  hips: Hips
  spine: Ab
  chest: Chest
  neck: Neck
  head: Head
  l_clavicle: LeftCollar
  l_upper_arm: LeftShoulder
  l_forearm: LeftElbow
  l_hand: LeftWrist
  l_thigh: LeftHip
  l_shin: LeftKnee
  l_foot: LeftAnkle
  l_toe: [LeftToes, LeftToe]
  r_clavicle: RightCollar
  r_upper_arm: RightShoulder
  r_forearm: RightElbow
  r_hand: RightWrist
  r_thigh: RightHip
  r_shin: RightKnee
  r_foot: RightAnkle
  r_toe: [RightToes, RightToe]
