# PPO hyperparameters, one entry per environment id (rl-baselines3-zoo layout).
#
# MiniGrid entries: Table 6 of the paper ("PPO Parameters", Appendix C.1), exactly.
# Continuous entries: the table "PPO Parameters for Continuous Control" (Appendix C.2), completed
# from rl-baselines3-zoo (see the note above MountainCarContinuous-v0).
# Paper row -> SB3 argument: Parallel Envs -> n_envs, Steps -> n_timesteps, gamma -> gamma,
# alpha -> learning_rate, epsilon(Adam) -> policy_kwargs.optimizer_kwargs.eps,
# Grad. Clip -> max_grad_norm, Ratio Clip -> clip_range, Gae -> gae_lambda, Rollout -> n_steps,
# Epochs -> n_epochs, E. Coeff -> ent_coef.
#
# Keys Table 6 leaves open take SB3 2.9's PPO defaults and are NOT written here:
# batch_size 64, vf_coef 0.5, normalize_advantage True, clip_range_vf None, target_kl None;
# the continuous entries keep SB3's Adam eps 1e-5 (no epsilon row, none in the zoo).
# MiniGrid policies: Table 2's CNN (lrpg.nets.MiniGridCNN, 64 features) shared by linear actor and
# critic heads (net_arch []), Adam (Appendix C.1: "We used in all cases an Adam optimiser").
# Continuous policies: MLP (64, 64) with ReLU for the actor and for the critic (Appendix C.2),
# observations normalised by VecNormalize ("In all cases, algorithms are implemented with a state
# observation normalizer"), rewards too where the zoo's entry normalises them.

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

# Continuous entries (Appendix C.2): the paper says they use rl-baselines3-zoo's tuned settings,
# and its printed rows are the zoo's. So every key comes from the zoo's hyperparams/ppo.yml (the
# gym-era version, LunarLanderContinuous-v2; read at commit 00128b5d of DLR-RM/rl-baselines3-zoo;
# the MountainCarContinuous, LunarLanderContinuous and BipedalWalker entries have not changed
# since), except where the paper prints another value, which is kept. Each key says where it
# comes from: [paper] the printed row (equal to the zoo's unless noted), [zoo] the zoo only,
# [paper C.2] the appendix's text, [SB3] a default neither sets.
# normalize: the zoo's `normalize: true` is VecNormalize's default, observations AND rewards,
# with the algorithm's gamma (rl_zoo's exp_manager sets normalize_kwargs.gamma = gamma); where
# the zoo does not normalise, the paper's "state observation normalizer" asks for observations
# only (norm_reward false).
MountainCarContinuous-v0:
  policy: MlpPolicy
  n_envs: 1               # [paper]
  n_timesteps: 20000      # [paper]
  gamma: 0.9999           # [paper]
  learning_rate: 0.0003   # [paper] (zoo: 7.77e-05)
  max_grad_norm: 5.0      # [paper]
  clip_range: 0.2         # [paper] (zoo: 0.1)
  gae_lambda: 0.9         # [paper]
  n_epochs: 10            # [paper]
  ent_coef: 0.00429       # [paper]
  n_steps: 8              # [zoo]
  batch_size: 256         # [zoo] (larger than the 8-step rollout: SB3 takes minibatches of 8)
  vf_coef: 0.19           # [zoo]
  use_sde: true           # [zoo] gSDE, sde_sample_freq -1 [SB3]: noise drawn once per rollout
  normalize: {gamma: 0.9999}  # [zoo] normalize: true (observations and rewards)
  policy_kwargs:
    net_arch: [64, 64]    # [paper C.2]
    activation_fn: ReLU   # [paper C.2] (zoo: SB3's Tanh)
    log_std_init: -3.29   # [zoo]
    ortho_init: false     # [zoo]

LunarLanderContinuous:
  policy: MlpPolicy
  n_envs: 16              # [paper]
  n_timesteps: 1000000    # [paper]
  gamma: 0.999            # [paper]
  learning_rate: 0.0003   # [paper] (zoo: SB3's default, the same)
  max_grad_norm: 0.5      # [paper] (zoo: SB3's default, the same)
  clip_range: 0.2         # [paper] (zoo: SB3's default, the same)
  gae_lambda: 0.98        # [paper]
  n_epochs: 4             # [paper]
  ent_coef: 0.01          # [paper]
  n_steps: 1024           # [zoo]
  batch_size: 64          # [zoo]
  normalize: {norm_reward: false}  # [paper C.2] observations only (the zoo does not normalise)
  policy_kwargs:
    net_arch: [64, 64]    # [paper C.2]
    activation_fn: ReLU   # [paper C.2]

BipedalWalker-v3:
  policy: MlpPolicy
  n_envs: 32              # [paper]
  n_timesteps: 5000000    # [paper]
  gamma: 0.999            # [paper]
  learning_rate: 0.0003   # [paper]
  max_grad_norm: 0.5      # [paper] (zoo: SB3's default, the same)
  clip_range: 0.18        # [paper]
  gae_lambda: 0.95        # [paper]
  n_epochs: 10            # [paper]
  ent_coef: 0.0           # [paper]
  n_steps: 2048           # [zoo]
  batch_size: 64          # [zoo]
  normalize: {gamma: 0.999}  # [zoo] normalize: true (observations and rewards)
  policy_kwargs:
    net_arch: [64, 64]    # [paper C.2]
    activation_fn: ReLU   # [paper C.2]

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
