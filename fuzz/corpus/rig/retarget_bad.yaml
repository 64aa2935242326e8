name: t
joints:
  - {name: a, axis: y, limits: {min: -1, max: 1}}
retarget:
  joints:
    a: {bone: [spine, chest, spine, hips, head], weights: [1], component: "euler:ZZZ:9", relative_to: spine}
  ik:
    - {chain: [a, a, zz], target: tail, base: tail, scale: -1, weight: 7}
