envs:
- MiniGrid-LavaCrossingS9N1-v0
methods:
- ppo
overrides:
- ppo:n_timesteps=2500000
- protocol.conditions=[clean]
- trainer=jax
preset: converged
seeds:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
