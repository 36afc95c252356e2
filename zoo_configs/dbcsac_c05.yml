# DBCSAC with a bisimulation discount of 0.5 instead of gamma (bisim_discount=0.5).
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/cheetah-run-video-v0 -conf zoo_configs/dbcsac_c05.yml -f logs_c05 --seed 1
#
# The configuration of benchmarks/invariance_study.py whose encoder ignored held-out natural-video backgrounds best
# among the bisimulation variants without losing return (cartpole-swingup, 32x32, 32k env steps, 3 seeds: score
# 1.38 +- 0.08 against SAC's 1.87 +- 0.13 and the untrained encoder's 2.69, return 150 +- 24 against 147 +- 13; see
# docs/results.md for the whole table and its limits).
# Why it can help: the bisimulation target |r_i - r_j| + c * W2(P(z_i, a_i), P(z_j, a_j)) is a contraction with
# factor c per update. With c = gamma = 0.99 a latent difference that the dynamics model predicts (a slowly panning
# background) is almost a fixed point and fades by only 1% per update; with c = 0.5 it halves, so the metric forgets
# what the rewards do not support. The critic keeps gamma = 0.99.
# Everything else is zoo_configs/dbcsac.yml's (the authors' run scripts): batch 128, learning rates 1e-3 (temperature
# 1e-4, Adam beta1 0.5), initial temperature 0.1, critic tau 0.01, encoder tau 0.05, target/actor updates every 2nd
# step, hidden 1024, latent 50, 1000 random steps, 1e6 transitions of replay, 84x84 RGB, 3 stacked frames, action
# repeat 2, the same keys (tasks x distractor settings) and budget. Runs land in <log folder>/dbcsac/: give them their
# own folder (-f logs_c05 above) and rename it to plot next to DBC's, e.g.
#   mv logs_c05/dbcsac logs/dbcsac_c05 && sb3-dbc plot -f logs --algos dbcsac dbcsac_c05 --env sb3_dbc/cartpole-swingup-video-v0

sb3_dbc/cartpole-swingup-v0: &dbcsac_c05
  n_timesteps: 500000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.05
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.0001
  target_update_interval: 2
  actor_update_freq: 2
  bisim_coef: 0.5
  bisim_distance: smooth_l1_per_dim
  bisim_discount: 0.5
  transition_model: probabilistic
  objective_weight_decay: 1.0e-7
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2

# cartpole swingup
sb3_dbc/cartpole-swingup-ideal_gas-v0: *dbcsac_c05
sb3_dbc/cartpole-swingup-video-v0: &dbcsac_c05_video
  <<: *dbcsac_c05
  transition_model: ensemble

# reacher easy
sb3_dbc/reacher-easy-v0: *dbcsac_c05
sb3_dbc/reacher-easy-ideal_gas-v0: *dbcsac_c05
sb3_dbc/reacher-easy-video-v0: *dbcsac_c05_video

# cheetah run
sb3_dbc/cheetah-run-v0: *dbcsac_c05
sb3_dbc/cheetah-run-ideal_gas-v0: *dbcsac_c05
sb3_dbc/cheetah-run-video-v0: *dbcsac_c05_video

# walker walk
sb3_dbc/walker-walk-v0: *dbcsac_c05
sb3_dbc/walker-walk-ideal_gas-v0: *dbcsac_c05
sb3_dbc/walker-walk-video-v0: *dbcsac_c05_video

# ball in cup catch
sb3_dbc/ball_in_cup-catch-v0: *dbcsac_c05
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *dbcsac_c05
sb3_dbc/ball_in_cup-catch-video-v0: *dbcsac_c05_video

# finger spin
sb3_dbc/finger-spin-v0: *dbcsac_c05
sb3_dbc/finger-spin-ideal_gas-v0: *dbcsac_c05
sb3_dbc/finger-spin-video-v0: *dbcsac_c05_video

# walker stand
sb3_dbc/walker-stand-v0: *dbcsac_c05
sb3_dbc/walker-stand-ideal_gas-v0: *dbcsac_c05
sb3_dbc/walker-stand-video-v0: *dbcsac_c05_video

# walker run
sb3_dbc/walker-run-v0: *dbcsac_c05
sb3_dbc/walker-run-ideal_gas-v0: *dbcsac_c05
sb3_dbc/walker-run-video-v0: *dbcsac_c05_video

# hopper stand
sb3_dbc/hopper-stand-v0: *dbcsac_c05
sb3_dbc/hopper-stand-ideal_gas-v0: *dbcsac_c05
sb3_dbc/hopper-stand-video-v0: *dbcsac_c05_video

# hopper hop
sb3_dbc/hopper-hop-v0: *dbcsac_c05
sb3_dbc/hopper-hop-ideal_gas-v0: *dbcsac_c05
sb3_dbc/hopper-hop-video-v0: *dbcsac_c05_video
