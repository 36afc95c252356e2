# A CPU smoke sweep for `sb3-dbc sweep` (docs/sweeps.md): 2 methods x 2 seeds on cartpole-swingup at 32x32 pixels,
# 4 runs of 600 agent steps (4800 environment steps at action repeat 8), evaluated twice each; two runs at a time
# on a 2-core machine, well under 3 minutes of wall time with Ray's start-up.
#
#   sb3-dbc sweep zoo_configs/sweeps/smoke.yml --output sweeps/smoke        # a local Ray sized to this machine
#   sb3-dbc plot -f sweeps/smoke/base --env sb3_dbc/cartpole-swingup-v0    # the two methods, mean over seeds
#
# The methods take the demo's CPU-sized settings (zoo_configs/demo.yml) rather than the paper's.
methods:
  dbcsac:
    hyperparams: &small
      policy: CnnPolicy
      learning_rate: 0.001
      buffer_size: 600
      batch_size: 16
      learning_starts: 100
      tau: 0.01
      encoder_tau: 0.05
      ent_coef: auto_0.1
      policy_kwargs: "dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=16))"
  encodersac:   # the paper's "SAC": DBCSAC's agent with no auxiliary loss
    hyperparams: *small
envs:
  sb3_dbc/cartpole-swingup-v0:
    image_size: 32
    frame_stack: 3
    action_repeat: 8
    render_quality: fast
seeds: [0, 1]
n_timesteps: 600
eval_freq: 300
eval_episodes: 1
