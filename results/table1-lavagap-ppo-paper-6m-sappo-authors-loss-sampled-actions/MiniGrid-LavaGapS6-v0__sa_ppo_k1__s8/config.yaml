algo: ppo
env_id: MiniGrid-LavaGapS6-v0
hyperparams:
  clip_range: 0.2
  ent_coef: 0.0
  gae_lambda: 0.95
  gamma: 0.95
  learning_rate: 0.001
  max_grad_norm: 1.0
  n_envs: 8
  n_epochs: 10
  n_steps: 256
  n_timesteps: 6000000
  normalize: false
  policy: MlpPolicy
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs:
      features_dim: 64
    net_arch: []
    optimizer_kwargs:
      eps: 1.0e-08
  trainer: jax
lrpg_version: 0.1.0
method: sa_ppo_k1
method_options:
  kappa: 1.0
  sa_loss: authors
noise:
  gaussian_std: 0.5
  uniform_bound: 2.0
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
  deterministic: false
  episode_seed: 100000
  n_envs: 10
  n_episodes: 50
  noise_seed: 0
seed: 8
