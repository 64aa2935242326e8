name: t
joints:
  - name: a
    axis: y
    limits: {min: -1, max: 1}
  - name: b
    parent: a
     axis: x
