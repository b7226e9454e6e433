envs:
- MiniGrid-LavaGapS6-v0
methods:
- ppo
- lr_ppo_ku
- lr_ppo_kg
- sa_ppo_k0.1
- sa_ppo_k2
overrides:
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
