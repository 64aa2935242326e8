name: x
bones:
  hips: [Hips, Hips, Hips, Hips, Hips, Hips, Hips, Hips, Hips, Hips]
  hed: Head
