# PPO hyperparameters, one entry per environment id (rl-baselines3-zoo layout).
#
# MiniGrid entries: Table 6 of the paper ("PPO Parameters", Appendix C.1), exactly.
# Continuous entries: the table "PPO Parameters for Continuous Control" (Appendix C.2), exactly.
# Paper row -> SB3 argument: Parallel Envs -> n_envs, Steps -> n_timesteps, gamma -> gamma,
# alpha -> learning_rate, epsilon(Adam) -> policy_kwargs.optimizer_kwargs.eps,
# Grad. Clip -> max_grad_norm, Ratio Clip -> clip_range, Gae -> gae_lambda, Rollout -> n_steps,
# Epochs -> n_epochs, E. Coeff -> ent_coef.
#
# Keys the tables leave open take SB3 2.9's PPO defaults and are NOT written here:
# batch_size 64, vf_coef 0.5, normalize_advantage True, clip_range_vf None, target_kl None;
# for the continuous entries also n_steps 2048 (no Rollout row) and Adam eps 1e-5 (no epsilon row).
# MiniGrid policies: Table 2's CNN (lrpg.nets.MiniGridCNN, 64 features) shared by linear actor and
# critic heads (net_arch []), Adam (Appendix C.1: "We used in all cases an Adam optimiser").
# Continuous policies: MLP (64, 64) with ReLU for the actor and for the critic (Appendix C.2),
# observations normalised by VecNormalize ("In all cases, algorithms are implemented with a state
# observation normalizer").

MiniGrid-LavaGapS6-v0:
  policy: MlpPolicy
  n_envs: 8
  n_timesteps: 6000000
  gamma: 0.95
  learning_rate: 0.001
  max_grad_norm: 1.0
  clip_range: 0.2
  gae_lambda: 0.95
  n_steps: 256
  n_epochs: 10
  ent_coef: 0.0
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}

MiniGrid-LavaCrossingS9N1-v0:
  policy: MlpPolicy
  n_envs: 8
  n_timesteps: 2000000
  gamma: 0.99
  learning_rate: 0.001
  max_grad_norm: 1.0
  clip_range: 0.2
  gae_lambda: 0.95
  n_steps: 512
  n_epochs: 10
  ent_coef: 0.1
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}

MiniGrid-Dynamic-Obstacles-6x6-v0:
  policy: MlpPolicy
  n_envs: 8
  n_timesteps: 800000
  gamma: 0.97
  learning_rate: 0.001
  max_grad_norm: 0.1
  clip_range: 0.2
  gae_lambda: 0.95
  n_steps: 256
  n_epochs: 10
  ent_coef: 0.01
  normalize: false
  policy_kwargs:
    features_extractor_class: MiniGridCNN
    features_extractor_kwargs: {features_dim: 64}
    net_arch: []
    optimizer_kwargs: {eps: 1.0e-8}

MountainCarContinuous-v0:
  policy: MlpPolicy
  n_envs: 1
  n_timesteps: 20000
  gamma: 0.9999
  learning_rate: 0.0003
  max_grad_norm: 5.0
  clip_range: 0.2
  gae_lambda: 0.9
  n_epochs: 10
  ent_coef: 0.00429
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: ReLU

LunarLanderContinuous:
  policy: MlpPolicy
  n_envs: 16
  n_timesteps: 1000000
  gamma: 0.999
  learning_rate: 0.0003
  max_grad_norm: 0.5
  clip_range: 0.2
  gae_lambda: 0.98
  n_epochs: 4
  ent_coef: 0.01
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: ReLU

BipedalWalker-v3:
  policy: MlpPolicy
  n_envs: 32
  n_timesteps: 5000000
  gamma: 0.999
  learning_rate: 0.0003
  max_grad_norm: 0.5
  clip_range: 0.18
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: ReLU

# Toy probe task (not the paper's): lrpg.toy_envs.SignMatch, the task of
# tests/algorithms/test_constraint.py, with its settings (SB3's MLP policy, 30k steps).
lrpg/SignMatch-v0:
  policy: MlpPolicy
  n_envs: 8
  n_timesteps: 30000
  n_steps: 32
  batch_size: 64
  n_epochs: 4
  learning_rate: 0.003
  stats_window_size: 20
  normalize: false
