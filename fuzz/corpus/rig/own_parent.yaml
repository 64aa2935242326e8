name: t
joints:
  - {name: a, parent: a}
