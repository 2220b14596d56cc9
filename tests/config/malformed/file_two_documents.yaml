# expect: not valid YAML
steps: 5
---
steps: 6
