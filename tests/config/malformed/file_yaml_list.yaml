# expect: a scenario must be a mapping
- network
- traffic
