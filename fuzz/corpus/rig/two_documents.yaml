%YAML 1.1
---
name: t
...
---
name: u
