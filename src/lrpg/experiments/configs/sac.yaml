# SAC hyperparameters, one entry per environment id (rl-baselines3-zoo layout).
#
# The table "SAC Parameters for Continuous Control" (Appendix C.2), exactly.
# Paper row -> SB3 argument: Steps -> n_timesteps, gamma -> gamma, alpha -> learning_rate,
# tau -> tau, Train Freq. -> train_freq, Grad. Steps -> gradient_steps,
# MLP Arch -> policy_kwargs.net_arch (actor and both critics).
#
# Keys the table leaves open take SB3 2.9's SAC defaults and are NOT written here:
# n_envs 1, buffer_size 1000000, learning_starts 100, batch_size 256, ent_coef "auto",
# target_update_interval 1, Adam eps 1e-8 (torch's default; SB3 sets none for SAC).
# Policies: MLP with ReLU (SB3's SAC default activation), observations normalised by VecNormalize
# (Appendix C.2: "In all cases, algorithms are implemented with a state observation normalizer").

MountainCarContinuous-v0:
  policy: MlpPolicy
  n_timesteps: 50000
  gamma: 0.9999
  learning_rate: 0.0003
  tau: 0.01
  train_freq: 32
  gradient_steps: 32
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]

LunarLanderContinuous:
  policy: MlpPolicy
  n_timesteps: 500000
  gamma: 0.99
  learning_rate: 0.00073
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  normalize: true
  policy_kwargs:
    net_arch: [400, 300]

BipedalWalker-v3:
  policy: MlpPolicy
  n_timesteps: 500000
  gamma: 0.98
  learning_rate: 0.00073
  tau: 0.01
  train_freq: 64
  gradient_steps: 64
  normalize: true
  policy_kwargs:
    net_arch: [400, 300]
