# Blender dotted names (Rigify metarig and armatures like it; ReActIdle
# 003_genuine.bvh): pelvis/spine/spine.001..., shoulder.L, upper_arm.L,
# forearm.L, hand.L, thigh.L, shin.L, foot.L, toe.L. In the Rigify metarig
# the chest is spine.003 and the head spine.006; smaller armatures stop at
# spine.001 and call the head "face", so several candidates are listed.
name: blender
description: Blender dotted names (spine.001, shoulder.L, upper_arm.L, thigh.L)
detect: [spine.001, shoulder.L, upper_arm.L, thigh.L, shin.L]
bones:
  hips: [pelvis, hips, spine]
  spine: [spine, spine.001]
  chest: [spine.003, spine.002, spine.001]
  neck: [neck, spine.004]
  head: [head, face, spine.006]
  l_clavicle: shoulder.L
  l_upper_arm: upper_arm.L
  l_forearm: forearm.L
  l_hand: hand.L
  l_thigh: thigh.L
  l_shin: shin.L
  l_foot: foot.L
  l_toe: toe.L
  r_clavicle: shoulder.R
  r_upper_arm: upper_arm.R
  r_forearm: forearm.R
  r_hand: hand.R
  r_thigh: thigh.R
  r_shin: shin.R
  r_foot: foot.R
  r_toe: toe.R
