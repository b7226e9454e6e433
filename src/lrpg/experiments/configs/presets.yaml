# Presets: what a sweep runs when no methods/envs/seeds are given, and the changes a preset makes
# to the tables of <algo>.yaml and to the evaluation protocol (lrpg.experiments.protocol).
#
# hyperparams: {<algo>: {<env id>: {key: value}}} overrides configs/<algo>.yaml.
# protocol: overrides lrpg.experiments.protocol.DEFAULT_PROTOCOL.
# method_options: {<method or sa_ppo>: {...}} overrides a method's options.
# groups: [{methods: [...], envs: [...]}] further products run besides methods x envs when a
# sweep names neither --methods nor --envs.

paper:
  description: >-
    The paper's scale (Section 6, Appendix C): Tables 3 and 6 and the continuous-control tables
    as they are, 10 agents per method, 50 evaluation episodes per condition, SA-PPO with
    kappa in {0.1, 1, 2} (best per entry). Table 1 and the adversarial table (the eight
    discrete-control methods on the three MiniGrid tasks) and, as a group, Table 4 (PPO, LR-PPO,
    SA-PPO, SAC, LR-SAC with both kernels on the three continuous tasks). --methods or --envs select one
    product of methods and environments instead.
  methods: [ppo, lr_ppo_ku, lr_ppo_kg, sa_ppo, a2c, lr_a2c_ku, lr_a2c_kg, lr_a2c_kd]
  envs: [MiniGrid-LavaGapS6-v0, MiniGrid-LavaCrossingS9N1-v0, MiniGrid-Dynamic-Obstacles-6x6-v0]
  groups:
    - methods: [ppo, lr_ppo_ku, lr_ppo_kg, sa_ppo, sac, lr_sac_ku, lr_sac_kg]
      envs: [MountainCarContinuous-v0, LunarLanderContinuous, BipedalWalker-v3]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  sa_ppo_kappas: [0.1, 1.0, 2.0]
  protocol:
    n_episodes: 50

converged:
  description: >-
    Table 1 and the adversarial table (the eight discrete-control methods on the three MiniGrid
    tasks) with the paper's hyperparameters and protocol and 10 agents, but for each
    environment and algorithm a step budget at which every method's learning curve has
    plateaued, measured on committed runs (lrpg report's plateaus.md; docs/results.md,
    "The converged preset", shows the curves and states each budget beside the paper's).
    Only PPO on LavaGap changes: 500k steps instead of 6M (at 250k the slowest method's
    curve plateaued at 131k). Every other budget stays the paper's, either because its curves
    plateaued within it (A2C on LavaGap by 0.53M of 2M, PPO on Dynamic-Obstacles by 0.40M of
    0.8M; PPO and LR-PPO(K_T^u) on LavaCrossing by 1.07M and 1.03M of 2M, just past the half,
    kept since every agent had learned and levelled off) or because the method did not learn
    at all in them (A2C on LavaCrossing and on Dynamic-Obstacles in the paper's 2M and 8M
    steps).
  methods: [ppo, lr_ppo_ku, lr_ppo_kg, sa_ppo, a2c, lr_a2c_ku, lr_a2c_kg, lr_a2c_kd]
  envs: [MiniGrid-LavaGapS6-v0, MiniGrid-LavaCrossingS9N1-v0, MiniGrid-Dynamic-Obstacles-6x6-v0]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  sa_ppo_kappas: [0.1, 1.0, 2.0]
  protocol:
    n_episodes: 50
  hyperparams:
    ppo:
      MiniGrid-LavaGapS6-v0: {n_timesteps: 500000}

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

tradeoff-toy:
  description: >-
    The utility-robustness trade-off on the toy probe task lrpg/SignMatch-v0 (J* = 10, a
    constant policy gets 5; noise bound 3, std 1.5, which swamps the sign): PPO and LR-PPO(K_T^u)
    with a strong robust term (beta1 0.05, beta2 1; K_T's gradient through pi(x), eq. 7, as in
    tests/algorithms/test_constraint.py), 30k steps, 2 agents per method, 50 evaluation
    episodes under clean, T1 and T2 with the *stochastic* policy (the one the constraint bounds:
    the argmax of any policy that leans towards the sign earns the full return, so a
    deterministic evaluation hides the trade-off). Give the tolerances on the command line:
    lrpg sweep --preset tradeoff-toy --tolerances 0.02,0.1,0.3 --out runs/tradeoff-toy
  methods: [ppo, lr_ppo_ku]
  envs: [lrpg/SignMatch-v0]
  seeds: [0, 1]
  protocol:
    n_episodes: 50
    deterministic: false
    conditions: [clean, T1, T2]
  method_options:
    lr_ppo_ku:
      lexicographic: {beta1: 0.05, beta2: 1.0}
      kt_gradient: clean

continuous-quick:
  description: >-
    Table 4's PPO rows at the size of a 2-core machine (measured in docs/results.md): PPO and
    LR-PPO(K_T^u) on MountainCarContinuous (the paper's full 20k steps) and
    LunarLanderContinuous (300k steps instead of 1M), 2 agents per method, 20 evaluation
    episodes per condition (clean, T1, T2). Only the step count changes: every other
    hyperparameter is the zoo-completed continuous table's.
  methods: [ppo, lr_ppo_ku]
  envs: [MountainCarContinuous-v0, LunarLanderContinuous]
  seeds: [0, 1]
  protocol:
    n_episodes: 20
  hyperparams:
    ppo:
      LunarLanderContinuous: {n_timesteps: 300000}
