# The scores the paper reports, transcribed from its LaTeX source
# (bounded-robustness-lrpg.tex): the MiniGrid environments from the extended table of Appendix
# C.1 ("Extended Reward Results", label tab:app, which repeats Table 1's rows clean, T1, T2 and
# T_adv^2 with the same numbers and adds T_adv^0.5 and T_adv^1), the continuous ones from Table 4
# (label tab:4).
#
# environment id -> condition -> table column -> [median, std]: the paper's entry, read as its
# median over agents ± the std across them (Section 6: 10 agents, "scores of the median agent";
# docs/design-notes.md on what the median is). Columns are the report's
# (lrpg.experiments.paper.TABLE_COLUMNS); sa_ppo is the paper's SA-PPO column (best kappa).
# Read by lrpg.experiments.paper.paper_scores; `lrpg report` puts them beside the measured
# entries (paper_comparison.md).
MiniGrid-LavaGapS6-v0:
  clean: {ppo: [0.95, 0.003], lr_ppo_ku: [0.95, 0.075], lr_ppo_kg: [0.95, 0.101], sa_ppo: [0.94, 0.068], a2c: [0.94, 0.004], lr_a2c_ku: [0.94, 0.005], lr_a2c_kg: [0.94, 0.003], lr_a2c_kd: [0.94, 0.006]}
  T1: {ppo: [0.8, 0.041], lr_ppo_ku: [0.95, 0.078], lr_ppo_kg: [0.93, 0.124], sa_ppo: [0.88, 0.064], a2c: [0.83, 0.061], lr_a2c_ku: [0.93, 0.019], lr_a2c_kg: [0.89, 0.032], lr_a2c_kd: [0.91, 0.088]}
  T2: {ppo: [0.92, 0.015], lr_ppo_ku: [0.95, 0.052], lr_ppo_kg: [0.95, 0.094], sa_ppo: [0.93, 0.05], a2c: [0.89, 0.029], lr_a2c_ku: [0.94, 0.008], lr_a2c_kg: [0.93, 0.011], lr_a2c_kd: [0.93, 0.021]}
  T_adv_0.5: {ppo: [0.56, 0.194], lr_ppo_ku: [0.93, 0.101], lr_ppo_kg: [0.91, 0.076], sa_ppo: [0.9, 0.123], a2c: [0.92, 0.034], lr_a2c_ku: [0.94, 0.003], lr_a2c_kg: [0.94, 0.007], lr_a2c_kd: [0.93, 0.015]}
  T_adv_1: {ppo: [0.2, 0.243], lr_ppo_ku: [0.9, 0.124], lr_ppo_kg: [0.68, 0.19], sa_ppo: [0.9, 0.135], a2c: [0.75, 0.123], lr_a2c_ku: [0.94, 0.006], lr_a2c_kg: [0.92, 0.038], lr_a2c_kd: [0.88, 0.084]}
  T_adv_2: {ppo: [0.01, 0.051], lr_ppo_ku: [0.71, 0.251], lr_ppo_kg: [0.21, 0.357], sa_ppo: [0.87, 0.116], a2c: [0.27, 0.119], lr_a2c_ku: [0.79, 0.069], lr_a2c_kg: [0.68, 0.127], lr_a2c_kd: [0.56, 0.249]}
MiniGrid-LavaCrossingS9N1-v0:
  clean: {ppo: [0.95, 0.023], lr_ppo_ku: [0.93, 0.05], lr_ppo_kg: [0.93, 0.018], sa_ppo: [0.88, 0.091], a2c: [0.91, 0.024], lr_a2c_ku: [0.91, 0.063], lr_a2c_kg: [0.9, 0.017], lr_a2c_kd: [0.92, 0.034]}
  T1: {ppo: [0.5, 0.11], lr_ppo_ku: [0.92, 0.053], lr_ppo_kg: [0.89, 0.029], sa_ppo: [0.64, 0.109], a2c: [0.66, 0.071], lr_a2c_ku: [0.78, 0.111], lr_a2c_kg: [0.72, 0.073], lr_a2c_kd: [0.76, 0.098]}
  T2: {ppo: [0.84, 0.061], lr_ppo_ku: [0.92, 0.05], lr_ppo_kg: [0.92, 0.021], sa_ppo: [0.85, 0.094], a2c: [0.78, 0.054], lr_a2c_ku: [0.83, 0.105], lr_a2c_kg: [0.86, 0.029], lr_a2c_kd: [0.87, 0.063]}
  T_adv_0.5: {ppo: [0.29, 0.098], lr_ppo_ku: [0.91, 0.081], lr_ppo_kg: [0.91, 0.054], sa_ppo: [0.87, 0.045], a2c: [0.56, 0.039], lr_a2c_ku: [0.51, 0.089], lr_a2c_kg: [0.43, 0.041], lr_a2c_kd: [0.68, 0.126]}
  T_adv_1: {ppo: [0.03, 0.022], lr_ppo_ku: [0.83, 0.122], lr_ppo_kg: [0.86, 0.132], sa_ppo: [0.87, 0.059], a2c: [0.27, 0.158], lr_a2c_ku: [0.25, 0.118], lr_a2c_kg: [0.17, 0.067], lr_a2c_kd: [0.43, 0.06]}
  T_adv_2: {ppo: [0, 0.004], lr_ppo_ku: [0.5, 0.171], lr_ppo_kg: [0.38, 0.02], sa_ppo: [0.82, 0.072], a2c: [0.06, 0.056], lr_a2c_ku: [0.04, 0.03], lr_a2c_kg: [0.01, 0.008], lr_a2c_kd: [0.09, 0.06]}
MiniGrid-Dynamic-Obstacles-6x6-v0:
  clean: {ppo: [0.91, 0.002], lr_ppo_ku: [0.91, 0.008], lr_ppo_kg: [0.91, 0.007], sa_ppo: [0.91, 0.131], a2c: [0.91, 0.011], lr_a2c_ku: [0.88, 0.02], lr_a2c_kg: [0.89, 0.009], lr_a2c_kd: [0.91, 0.013]}
  T1: {ppo: [0.23, 0.201], lr_ppo_ku: [0.77, 0.102], lr_ppo_kg: [0.61, 0.119], sa_ppo: [0.45, 0.188], a2c: [0.27, 0.104], lr_a2c_ku: [0.43, 0.108], lr_a2c_kg: [0.45, 0.162], lr_a2c_kd: [0.56, 0.27]}
  T2: {ppo: [0.5, 0.117], lr_ppo_ku: [0.75, 0.075], lr_ppo_kg: [0.7, 0.072], sa_ppo: [0.68, 0.49], a2c: [0.45, 0.086], lr_a2c_ku: [0.53, 0.109], lr_a2c_kg: [0.52, 0.161], lr_a2c_kd: [0.67, 0.203]}
  T_adv_0.5: {ppo: [0.74, 0.23], lr_ppo_ku: [0.89, 0.118], lr_ppo_kg: [0.85, 0.061], sa_ppo: [0.9, 0.142], a2c: [0.46, 0.214], lr_a2c_ku: [0.55, 0.197], lr_a2c_kg: [0.51, 0.371], lr_a2c_kd: [0.62, 0.249]}
  T_adv_1: {ppo: [0.26, 0.269], lr_ppo_ku: [0.79, 0.157], lr_ppo_kg: [0.68, 0.144], sa_ppo: [0.84, 0.15], a2c: [0.19, 0.284], lr_a2c_ku: [0.35, 0.197], lr_a2c_kg: [0.23, 0.37], lr_a2c_kd: [0.1, 0.379]}
  T_adv_2: {ppo: [-0.49, 0.312], lr_ppo_ku: [0.51, 0.234], lr_ppo_kg: [0.33, 0.202], sa_ppo: [0.55, 0.17], a2c: [-0.54, 0.209], lr_a2c_ku: [-0.21, 0.192], lr_a2c_kg: [-0.53, 0.261], lr_a2c_kd: [-0.51, 0.26]}
MountainCarContinuous-v0:
  clean: {ppo: [94.77, 0.26], lr_ppo_ku: [93.17, 0.89], lr_ppo_kg: [94.66, 1.61], sa_ppo: [88.69, 3.93], sac: [93.52, 0.05], lr_sac_ku: [94.43, 0.19], lr_sac_kg: [93.84, 0.05]}
  T1: {ppo: [88.67, 1.41], lr_ppo_ku: [91.46, 1.22], lr_ppo_kg: [94.91, 1.35], sa_ppo: [88.41, 3.99], sac: [1.89, 65.31], lr_sac_ku: [71.81, 13.04], lr_sac_kg: [76.9, 7.11]}
  T2: {ppo: [92.22, 1.11], lr_ppo_ku: [92.4, 1.28], lr_ppo_kg: [94.76, 1.42], sa_ppo: [89.32, 3.79], sac: [-27.82, 73.1], lr_sac_ku: [72.93, 8.57], lr_sac_kg: [69.41, 13.03]}
LunarLanderContinuous:
  clean: {ppo: [267.99, 38.04], lr_ppo_ku: [269.76, 22.93], lr_ppo_kg: [243.08, 37.03], sa_ppo: [220.18, 98.78], sac: [268.96, 51.52], lr_sac_ku: [275.17, 14.04], lr_sac_kg: [282.24, 15.95]}
  T1: {ppo: [156.09, 22.87], lr_ppo_ku: [280.91, 20.34], lr_ppo_kg: [182.8, 49.26], sa_ppo: [164.53, 45.48], sac: [128.18, 17.73], lr_sac_ku: [187.64, 76.3], lr_sac_kg: [153.81, 33.16]}
  T2: {ppo: [158.02, 46.57], lr_ppo_ku: [276.76, 16.2], lr_ppo_kg: [212.62, 37.56], sa_ppo: [221.84, 73.61], sac: [140.92, 20.61], lr_sac_ku: [187.82, 25.27], lr_sac_kg: [158.18, 28.6]}
BipedalWalker-v3:
  clean: {ppo: [265.39, 82.36], lr_ppo_ku: [261.39, 83.19], lr_ppo_kg: [276.66, 44.85], sa_ppo: [251.6, 103.08], sac: [236.39, 157.03], lr_sac_ku: [302.56, 70.79], lr_sac_kg: [313.56, 52.17]}
  T1: {ppo: [174.15, 170.3], lr_ppo_ku: [253.56, 72.66], lr_ppo_kg: [220.28, 118.61], sa_ppo: [264.69, 61.63], sac: [203.93, 167.83], lr_sac_ku: [241.45, 124.54], lr_sac_kg: [241.6, 139.93]}
  T2: {ppo: [135.16, 182.3], lr_ppo_ku: [243.27, 89.86], lr_ppo_kg: [265.37, 80.6], sa_ppo: [255.21, 90.61], sac: [84.1, 198.12], lr_sac_ku: [198.2, 151.64], lr_sac_kg: [229.75, 166.87]}
