# Presets: what a sweep runs when no methods/envs/seeds are given, and the changes a preset makes
# to the tables of <algo>.yaml and to the evaluation protocol (lrpg.experiments.protocol).
#
# hyperparams: {<algo>: {<env id>: {key: value}}} overrides configs/<algo>.yaml.
# protocol: overrides lrpg.experiments.protocol.DEFAULT_PROTOCOL.
# method_options: {<method or sa_ppo>: {...}} overrides a method's options.

paper:
  description: >-
    The paper's scale (Section 6, Appendix C): Tables 3 and 6 and the continuous-control tables
    as they are, 10 agents per method, 50 evaluation episodes per condition, SA-PPO with
    kappa in {0.1, 1, 2} (best per entry).
  methods: [ppo, lr_ppo_ku, lr_ppo_kg, sa_ppo, a2c, lr_a2c_ku, lr_a2c_kg, lr_a2c_kd]
  envs: [MiniGrid-LavaGapS6-v0, MiniGrid-LavaCrossingS9N1-v0, MiniGrid-Dynamic-Obstacles-6x6-v0]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  sa_ppo_kappas: [0.1, 1.0, 2.0]
  protocol:
    n_episodes: 50

quick:
  description: >-
    The same protocol at the size of a 2-core machine (make demo; measured in docs/results.md):
    LavaGap with Table 6's PPO hyperparameters but 100k steps instead of 6M, 2 agents per
    method, 20 evaluation episodes per condition (all six conditions), SA-PPO with kappa 1
    only and a 2-step training attack (the evaluation attack keeps 10 SGLD steps).
  methods: [ppo, lr_ppo_ku, lr_ppo_kg, sa_ppo]
  envs: [MiniGrid-LavaGapS6-v0]
  seeds: [0, 1]
  sa_ppo_kappas: [1.0]
  protocol:
    n_episodes: 20
  hyperparams:
    ppo:
      MiniGrid-LavaGapS6-v0: {n_timesteps: 100000}
  method_options:
    sa_ppo: {attack_steps: 2}
