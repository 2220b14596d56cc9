# expect: traffic
name: malformed
seed: 0
steps: 5
traffic: [100, 6, 2]
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
