"""Training the G1's own locomotion policy in MuJoCo: env, rewards, randomization, PPO, export.

Layout contract: shared/locomotion_policy.py. `python -m fleet.legged.train`, then
`python -m fleet.legged.evaluate`. Training needs the optional extra `train` (torch, rsl-rl-lib).
"""
