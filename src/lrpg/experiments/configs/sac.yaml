# SAC hyperparameters, one entry per environment id (rl-baselines3-zoo layout).
#
# The table "SAC Parameters for Continuous Control" (Appendix C.2), completed from
# rl-baselines3-zoo: the paper says these runs use the zoo's tuned settings, and its printed rows
# are the zoo's. Every key comes from the zoo's hyperparams/sac.yml (the gym-era version,
# LunarLanderContinuous-v2; read at commit 00128b5d of DLR-RM/rl-baselines3-zoo), except where
# the paper prints another value, which is kept. Each key says where it comes from: [paper] the
# printed row (equal to the zoo's unless noted), [zoo] the zoo only, [paper C.2] the appendix's
# text.
# Paper row -> SB3 argument: Steps -> n_timesteps, gamma -> gamma, alpha -> learning_rate,
# tau -> tau, Train Freq. -> train_freq, Grad. Steps -> gradient_steps,
# MLP Arch -> policy_kwargs.net_arch (actor and both critics).
#
# Keys neither sets take SB3 2.9's SAC defaults and are NOT written here: n_envs 1,
# target_update_interval 1, sde_sample_freq -1, Adam eps 1e-8 (torch's default).
# Policies: MLP with ReLU (SB3's SAC default activation), observations (not rewards: the zoo does
# not normalise these entries) normalised by VecNormalize (Appendix C.2: "In all cases, algorithms
# are implemented with a state observation normalizer").

MountainCarContinuous-v0:
  policy: MlpPolicy
  n_timesteps: 50000      # [paper]
  gamma: 0.9999           # [paper]
  learning_rate: 0.0003   # [paper]
  tau: 0.01               # [paper]
  train_freq: 32          # [paper]
  gradient_steps: 32      # [paper]
  buffer_size: 50000      # [zoo]
  batch_size: 512         # [zoo]
  ent_coef: 0.1           # [zoo]
  learning_starts: 0      # [zoo]
  use_sde: true           # [zoo] gSDE
  normalize: {norm_reward: false}  # [paper C.2] observations only (the zoo does not normalise)
  policy_kwargs:
    net_arch: [64, 64]    # [paper]
    log_std_init: -3.67   # [zoo]

LunarLanderContinuous:
  policy: MlpPolicy
  n_timesteps: 500000     # [paper]
  gamma: 0.99             # [paper]
  learning_rate: lin_7.3e-4  # [zoo] from 7.3e-4 linearly to 0; the paper prints the initial 7.3e-4
  tau: 0.01               # [paper]
  train_freq: 1           # [paper]
  gradient_steps: 1       # [paper]
  buffer_size: 1000000    # [zoo]
  batch_size: 256         # [zoo]
  ent_coef: auto          # [zoo]
  learning_starts: 10000  # [zoo]
  normalize: {norm_reward: false}  # [paper C.2] observations only (the zoo does not normalise)
  policy_kwargs:
    net_arch: [400, 300]  # [paper]

BipedalWalker-v3:
  policy: MlpPolicy
  n_timesteps: 500000     # [paper]
  gamma: 0.98             # [paper]
  learning_rate: 0.00073  # [paper]
  tau: 0.01               # [paper] (zoo: 0.02)
  train_freq: 64          # [paper]
  gradient_steps: 64      # [paper]
  buffer_size: 300000     # [zoo]
  batch_size: 256         # [zoo]
  ent_coef: auto          # [zoo]
  learning_starts: 10000  # [zoo]
  use_sde: true           # [zoo] gSDE
  normalize: {norm_reward: false}  # [paper C.2] observations only (the zoo does not normalise)
  policy_kwargs:
    net_arch: [400, 300]  # [paper]
    log_std_init: -3      # [zoo]
