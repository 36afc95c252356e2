# DBCSAC on the Distracting Control Suite's setting (Stone et al. 2021) of the DBC paper's six DMC tasks
# (cartpole swingup, reacher easy, cheetah run, walker walk, ball_in_cup catch, finger spin), rl-baselines3-zoo format.
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/cheetah-run-dcs_easy-v0 -conf zoo_configs/dbcsac_dcs.yml --seed 1
#
# Keys are the difficulty preset ids sb3_dbc/<domain>-<task>-dcs_<level>-v0 (level easy, medium or hard): make_dmc_env
# with difficulty="easy" / "medium" / "hard" (sb3_dbc.envs.scene_axes.DIFFICULTY_PRESETS). Each level sets all three
# axes at its scale (0.1 / 0.2 / 0.3): the agent's colours, the camera pose, and a video background of 4 / 8 / all
# videos, with the suite's per-domain ground-plane alpha; every axis is static (redrawn per episode, held within it),
# the suite's default. Pass e.g. --env-kwargs color_dynamic:True camera_dynamic:True background_dynamic:True for the
# dynamic setting. With no video files the background is the offline default (pans over photographs bundled with
# scikit-image); for the suite's setting give the DAVIS 2017 training videos, e.g.
#   --env-kwargs video_dir:"'/data/davis2017/train'"
# and evaluate on the validation videos with --eval-env-kwargs video_dir:"'/data/davis2017/val'".
#
# Hyperparameters: zoo_configs/dbcsac.yml's natural-video entries (the authors' run scripts, ensemble transition
# model), same env settings (84x84 RGB, 3 stacked frames, action repeat 2) and budget (500k agent steps).

# cartpole swingup
sb3_dbc/cartpole-swingup-dcs_easy-v0: &dbcsac_dcs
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
  transition_model: ensemble
  objective_weight_decay: 1.0e-7
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2
sb3_dbc/cartpole-swingup-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/cartpole-swingup-dcs_hard-v0: *dbcsac_dcs

# reacher easy
sb3_dbc/reacher-easy-dcs_easy-v0: *dbcsac_dcs
sb3_dbc/reacher-easy-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/reacher-easy-dcs_hard-v0: *dbcsac_dcs

# cheetah run
sb3_dbc/cheetah-run-dcs_easy-v0: *dbcsac_dcs
sb3_dbc/cheetah-run-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/cheetah-run-dcs_hard-v0: *dbcsac_dcs

# walker walk
sb3_dbc/walker-walk-dcs_easy-v0: *dbcsac_dcs
sb3_dbc/walker-walk-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/walker-walk-dcs_hard-v0: *dbcsac_dcs

# ball_in_cup catch
sb3_dbc/ball_in_cup-catch-dcs_easy-v0: *dbcsac_dcs
sb3_dbc/ball_in_cup-catch-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/ball_in_cup-catch-dcs_hard-v0: *dbcsac_dcs

# finger spin
sb3_dbc/finger-spin-dcs_easy-v0: *dbcsac_dcs
sb3_dbc/finger-spin-dcs_medium-v0: *dbcsac_dcs
sb3_dbc/finger-spin-dcs_hard-v0: *dbcsac_dcs
