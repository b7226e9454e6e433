# A2C hyperparameters, one entry per environment id (rl-baselines3-zoo layout).
#
# Table 3 of the paper ("A2C Parameters", Appendix C.1), exactly.
# Paper row -> SB3 argument: Parallel Envs -> n_envs, Steps -> n_timesteps, gamma -> gamma,
# alpha -> learning_rate, epsilon(Adam) -> policy_kwargs.optimizer_kwargs.eps,
# Grad. Clip -> max_grad_norm, Gae -> gae_lambda, Rollout -> n_steps, E. Coeff -> ent_coef,
# V. Coeff -> vf_coef.
#
# The paper uses Adam ("We used in all cases an Adam optimiser"); SB3's A2C defaults to RMSprop,
# hence use_rms_prop: false (SB3 then builds Adam) with the table's eps.
# Keys the table leaves open take SB3 2.9's A2C defaults and are NOT written here:
# normalize_advantage False, use_sde False.
# Policies: Table 2's CNN (lrpg.nets.MiniGridCNN, 64 features) shared by linear actor and critic
# heads (net_arch []).

MiniGrid-LavaGapS6-v0:
  policy: MlpPolicy
  n_envs: 16
  n_timesteps: 2000000
  gamma: 0.99
  learning_rate: 0.00176
  max_grad_norm: 0.9
  gae_lambda: 0.95
  n_steps: 64
  ent_coef: 0.01
  vf_coef: 0.05
  use_rms_prop: false
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}

MiniGrid-LavaCrossingS9N1-v0:
  policy: MlpPolicy
  n_envs: 16
  n_timesteps: 2000000
  gamma: 0.99
  learning_rate: 0.00176
  max_grad_norm: 0.9
  gae_lambda: 0.95
  n_steps: 64
  ent_coef: 0.014
  vf_coef: 0.05
  use_rms_prop: false
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}

MiniGrid-Dynamic-Obstacles-6x6-v0:
  policy: MlpPolicy
  n_envs: 16
  n_timesteps: 8000000
  gamma: 0.98
  learning_rate: 0.00181
  max_grad_norm: 0.5
  gae_lambda: 0.95
  n_steps: 64
  ent_coef: 0.011
  vf_coef: 0.88
  use_rms_prop: false
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}
