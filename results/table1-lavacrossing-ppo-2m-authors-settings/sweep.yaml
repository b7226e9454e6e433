envs:
- MiniGrid-LavaCrossingS9N1-v0
methods:
- lr_ppo_ku
- lr_ppo_kg
overrides:
- method_options.lexicographic.k1_estimate=surrogate
- method_options.lexicographic.reference=mean
- method_options.lexicographic.window=25
- method_options.lexicographic.eta=0.002
- method_options.lexicographic.violation_scale=none
- trainer=jax
preset: converged
seeds:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
