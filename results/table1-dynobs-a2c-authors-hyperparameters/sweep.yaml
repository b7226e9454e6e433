envs:
- MiniGrid-Dynamic-Obstacles-6x6-v0
methods:
- a2c
overrides:
- a2c:n_timesteps=800000
- a2c:n_envs=8
- a2c:n_steps=256
- a2c:gamma=0.99
- a2c:learning_rate=0.001
- a2c:ent_coef=0.0
- a2c:vf_coef=0.5
- a2c:max_grad_norm=0.5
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
