# PPO hyperparameters for BallCatch-v0: an rl-baselines3-zoo hyperparameter file.
#
# rl-zoo loads it unchanged (the nonlinear plant through --env-kwargs):
#   python -m rl_zoo3.train --algo ppo --env BallCatch-v0 --gym-packages ballcatch_env \
#       --conf-file benchmarks/training/ppo.yml [--env-kwargs dynamics:"'nonlinear'"]
# ballcatch-train reads the same mapping, then its own section `ballcatch-train:` below
# (rl-zoo never reads it): evaluation and process settings, and per-plant changes.
# Override single keys with `ballcatch-train --set key=value` (dotted keys reach into
# mappings, e.g. `--set policy_kwargs.net_arch=[64,64]`).
BallCatch-v0:
  n_envs: 8                 # copies of gym.make("BallCatch-v0", dynamics=...)
  n_timesteps: 6000000      # the shipped linear agent's budget (ballcatch-train --timesteps overrides)
  policy: MlpPolicy
  # a Python expression, as rl-zoo wants it; ballcatch-train parses it without eval
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.Tanh, log_std_init=-0.5)"
  learning_rate: 3.0e-4     # a float, or "lin_<float>" for a linear decay to 0
  n_steps: 256              # per env: 8 x 256 = 2048 transitions per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.95               # 0.95 / 0.9 learned much faster than 0.98 / 0.99 in tuning (30-step episodes)
  gae_lambda: 0.95
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  max_grad_norm: 0.5
  target_kl: null
  normalize:                # VecNormalize, saved with the model
    norm_obs: true
    norm_reward: false      # raw rewards learned far faster in tuning (0.36 vs 0.09 success at 600k steps)
    clip_obs: 10.0

ballcatch-train:
  vec_env: dummy            # dummy | subproc
  torch_threads: 1
  eval_freq: 100000         # environment steps between evaluations
  eval_episodes: 200        # reset(seed=eval_seed + i), i < eval_episodes
  eval_seed: 1000000        # disjoint from the benchmark set (10_000 + i)
  linear: {}
  nonlinear:
    n_timesteps: 2500000    # the shipped nonlinear agent's budget
