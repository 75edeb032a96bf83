"""Deep RL on the flying drone (UAVFlight-v0): advice wrappers for any agent, trainers, agents.

- `deep.advice`: `PolicyShaping` and `RewardShaping`, Gymnasium wrappers that are Algorithm 1's
  two doors for an agent that is not ours (NumPy only).
- `deep.trainers`: trainers for continuous state: the tabular trainer lifted to the flight
  (the cell under the estimated position), and a deep agent as trainer.
- `deep.dqn`, `deep.sac`: Double DQN and SAC, CleanRL style, one file each, on PyTorch (the
  optional extra `dronecoach[deep]`); imported only when used.

See docs/deep.md.
"""
