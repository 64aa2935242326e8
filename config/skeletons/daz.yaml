# DAZ Studio / Poser figures (creativeinquiry *-daz.bvh, pirouette.bvh):
# hip -> abdomen -> chest -> neck -> head; lCollar, lShldr, lForeArm, lHand;
# lButtock (a stub) -> lThigh -> lShin -> lFoot. Genesis figures spell some
# joints differently (pelvis, abdomenLower, chestUpper, lShldrBend ...), so
# those come second.
name: daz
description: DAZ/Poser names (hip, abdomen, chest, lCollar, lShldr, lThigh, lShin)
detect: [abdomen, lButtock, rButtock, lShldr, lCollar]
bones:
  hips: [hip, pelvis]
  spine: [abdomen, abdomenLower]
  chest: [chest, chestUpper, abdomen2]
  neck: [neck, neckLower]
  head: head
  l_clavicle: lCollar
  l_upper_arm: [lShldr, lShldrBend]
  l_forearm: [lForeArm, lForearmBend]
  l_hand: lHand
  l_thigh: [lThigh, lThighBend]
  l_shin: lShin
  l_foot: lFoot
  l_toe: [lToe, lMetatarsals]
  r_clavicle: rCollar
  r_upper_arm: [rShldr, rShldrBend]
  r_forearm: [rForeArm, rForearmBend]
  r_hand: rHand
  r_thigh: [rThigh, rThighBend]
  r_shin: rShin
  r_foot: rFoot
  r_toe: [rToe, rMetatarsals]
