envs:
- MiniGrid-LavaGapS6-v0
methods:
- sa_ppo_k1
overrides:
- method_options.sa_loss=authors
- trainer=jax
preset: paper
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
