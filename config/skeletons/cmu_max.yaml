# CMU Graphics Lab mocap as converted for 3ds Max / the original Biped-style
# BVH release (bvh11 131_*.bvh, creativeinquiry 94_01.bvh, animated-drawings
# cmu1): LeftHip is the thigh, LeftShoulder the upper arm, LeftCollar the
# clavicle, lowerback -> Chest -> Chest2 -> lowerneck -> Neck -> Head.
name: cmu_max
description: CMU mocap, 3ds Max-style names (LeftHip, LeftKnee, Chest2, lowerneck)
detect: [lowerback, Chest2, lowerneck, LHipJoint, lhand]
bones:
  hips: Hips
  spine: lowerback
  chest: [Chest2, Chest]
  neck: [lowerneck, Neck]
  head: Head
  l_clavicle: LeftCollar
  l_upper_arm: LeftShoulder
  l_forearm: LeftElbow
  l_hand: LeftWrist
  l_thigh: LeftHip
  l_shin: LeftKnee
  l_foot: LeftAnkle
  l_toe: LeftToe
  r_clavicle: RightCollar
  r_upper_arm: RightShoulder
  r_forearm: RightElbow
  r_hand: RightWrist
  r_thigh: RightHip
  r_shin: RightKnee
  r_foot: RightAnkle
  r_toe: RightToe
