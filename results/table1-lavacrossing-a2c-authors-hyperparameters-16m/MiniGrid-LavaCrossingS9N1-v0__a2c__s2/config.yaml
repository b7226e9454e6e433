algo: a2c
env_id: MiniGrid-LavaCrossingS9N1-v0
hyperparams:
  ent_coef: 0.0
  gae_lambda: 0.95
  gamma: 0.999
  learning_rate: 0.001
  max_grad_norm: 0.5
  n_envs: 8
  n_steps: 512
  n_timesteps: 16000000
  normalize: false
  policy: MlpPolicy
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs:
      features_dim: 64
    net_arch: []
    optimizer_kwargs:
      eps: 1.0e-08
  reward_scale: 10
  trainer: jax
  use_rms_prop: false
  vf_coef: 0.5
lrpg_version: 0.1.0
method: a2c
method_options: {}
noise:
  gaussian_std: 0.5
  uniform_bound: 1.5
preset: paper
protocol:
  attack_method: sgld
  attack_norm: l2
  attack_steps: 10
  conditions:
  - clean
  - T1
  - T2
  - T_adv_0.5
  - T_adv_1
  - T_adv_2
  deterministic: true
  episode_seed: 100000
  n_envs: 10
  n_episodes: 50
  noise_seed: 0
seed: 2
