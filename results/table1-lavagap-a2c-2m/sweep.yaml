envs:
- MiniGrid-LavaGapS6-v0
methods:
- a2c
- lr_a2c_ku
- lr_a2c_kg
- lr_a2c_kd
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
