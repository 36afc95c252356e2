# DBCSAC with the robust-DBC guards (Kemertas & Aumentado-Armstrong 2021) on DBC's distance
# (latent_max_norm, intrinsic_reward_coef).
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/cheetah-run-video-v0 -conf zoo_configs/dbcsac_robust.yml -f logs_robust --seed 1
#
# Everything but the auxiliary objective is DBCSAC's, with zoo_configs/dbcsac.yml's values (the authors' run
# scripts): batch 128, learning rates 1e-3 (temperature 1e-4, Adam beta1 0.5), initial temperature 0.1, critic tau
# 0.01, encoder tau 0.05, target/actor updates every 2nd step, discount 0.99, hidden 1024, latent 50, 1000 random
# steps, 1e6 transitions of replay (FrameStackReplayBuffer). Same keys (tasks x distractor settings), same env
# (84x84 RGB, 3 stacked frames, action repeat 2) and budget (n_timesteps = agent steps; 500k = 1M env steps) as
# zoo_configs/dbcsac.yml, so the runs compare like with like. They land in <log folder>/dbcsac/ as DBC's do: give
# them their own folder (-f logs_robust above) and, to plot them next to DBC's runs in logs/, rename the folder:
#   mv logs_robust/dbcsac logs/dbcsac_robust && sb3-dbc plot -f logs --algos dbcsac dbcsac_robust --env sb3_dbc/cheetah-run-video-v0
# The distractor comes from the id: -v0 none, -ideal_gas-v0 simple distractors, -video-v0 natural video
# (see zoo_configs/dbcsac.yml for the video files).
# latent_max_norm 100 = half robust DBC's bound on the metric, 0.5 * (r_max - r_min) / (1 - gamma), with rewards in
# [0, 2] per agent step at action repeat 2 (L1 ball, as DBC's distance is L1-like). intrinsic_reward_coef 0.1 (the
# dynamics model's squared prediction error added to the rewards of the bisimulation target) is our choice, untuned.

sb3_dbc/cartpole-swingup-v0: &dbcsac_robust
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
  latent_max_norm: 100.0
  intrinsic_reward_coef: 0.1
  transition_model: probabilistic
  objective_weight_decay: 1.0e-7
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2

# cartpole swingup
sb3_dbc/cartpole-swingup-ideal_gas-v0: *dbcsac_robust
sb3_dbc/cartpole-swingup-video-v0: &dbcsac_robust_video
  <<: *dbcsac_robust
  transition_model: ensemble

# reacher easy
sb3_dbc/reacher-easy-v0: *dbcsac_robust
sb3_dbc/reacher-easy-ideal_gas-v0: *dbcsac_robust
sb3_dbc/reacher-easy-video-v0: *dbcsac_robust_video

# cheetah run
sb3_dbc/cheetah-run-v0: *dbcsac_robust
sb3_dbc/cheetah-run-ideal_gas-v0: *dbcsac_robust
sb3_dbc/cheetah-run-video-v0: *dbcsac_robust_video

# walker walk
sb3_dbc/walker-walk-v0: *dbcsac_robust
sb3_dbc/walker-walk-ideal_gas-v0: *dbcsac_robust
sb3_dbc/walker-walk-video-v0: *dbcsac_robust_video

# ball in cup catch
sb3_dbc/ball_in_cup-catch-v0: *dbcsac_robust
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *dbcsac_robust
sb3_dbc/ball_in_cup-catch-video-v0: *dbcsac_robust_video

# finger spin
sb3_dbc/finger-spin-v0: *dbcsac_robust
sb3_dbc/finger-spin-ideal_gas-v0: *dbcsac_robust
sb3_dbc/finger-spin-video-v0: *dbcsac_robust_video

# walker stand
sb3_dbc/walker-stand-v0: *dbcsac_robust
sb3_dbc/walker-stand-ideal_gas-v0: *dbcsac_robust
sb3_dbc/walker-stand-video-v0: *dbcsac_robust_video

# walker run
sb3_dbc/walker-run-v0: *dbcsac_robust
sb3_dbc/walker-run-ideal_gas-v0: *dbcsac_robust
sb3_dbc/walker-run-video-v0: *dbcsac_robust_video

# hopper stand
sb3_dbc/hopper-stand-v0: *dbcsac_robust
sb3_dbc/hopper-stand-ideal_gas-v0: *dbcsac_robust
sb3_dbc/hopper-stand-video-v0: *dbcsac_robust_video

# hopper hop
sb3_dbc/hopper-hop-v0: *dbcsac_robust
sb3_dbc/hopper-hop-ideal_gas-v0: *dbcsac_robust
sb3_dbc/hopper-hop-video-v0: *dbcsac_robust_video
