# expect: not valid YAML (line
network:
  topology:
    kind: full
   n_agents: 2
