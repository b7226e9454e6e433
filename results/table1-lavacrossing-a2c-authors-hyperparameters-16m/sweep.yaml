envs:
- MiniGrid-LavaCrossingS9N1-v0
methods:
- a2c
overrides:
- a2c:n_timesteps=16000000
- a2c:n_envs=8
- a2c:n_steps=512
- a2c:gamma=0.999
- a2c:learning_rate=0.001
- a2c:ent_coef=0.0
- a2c:vf_coef=0.5
- a2c:max_grad_norm=0.5
- a2c:reward_scale=10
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
