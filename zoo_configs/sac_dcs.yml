# Plain SB3 SAC baseline on the Distracting Control Suite's setting, the same ids and env settings as
# zoo_configs/dbcsac_dcs.yml (hyperparameters and encoder: zoo_configs/sac.yml).
#
#   sb3-dbc train --algo sac --env sb3_dbc/cheetah-run-dcs_easy-v0 -conf zoo_configs/sac_dcs.yml --seed 1
#
# Keys: sb3_dbc/<domain>-<task>-dcs_<level>-v0 for the six tasks of the DBC paper's main table and the suite's levels
# easy, medium and hard (see zoo_configs/dbcsac_dcs.yml for what each level sets).

# cartpole swingup
sb3_dbc/cartpole-swingup-dcs_easy-v0: &sac_dcs
  n_timesteps: 500000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  target_update_interval: 2
  replay_buffer_class: "__import__('sb3_dbc').FrameStackReplayBuffer"
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_class=__import__('sb3_dbc').PixelEncoder,
    features_extractor_kwargs=dict(features_dim=50), share_features_extractor=False)"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2
sb3_dbc/cartpole-swingup-dcs_medium-v0: *sac_dcs
sb3_dbc/cartpole-swingup-dcs_hard-v0: *sac_dcs

# reacher easy
sb3_dbc/reacher-easy-dcs_easy-v0: *sac_dcs
sb3_dbc/reacher-easy-dcs_medium-v0: *sac_dcs
sb3_dbc/reacher-easy-dcs_hard-v0: *sac_dcs

# cheetah run
sb3_dbc/cheetah-run-dcs_easy-v0: *sac_dcs
sb3_dbc/cheetah-run-dcs_medium-v0: *sac_dcs
sb3_dbc/cheetah-run-dcs_hard-v0: *sac_dcs

# walker walk
sb3_dbc/walker-walk-dcs_easy-v0: *sac_dcs
sb3_dbc/walker-walk-dcs_medium-v0: *sac_dcs
sb3_dbc/walker-walk-dcs_hard-v0: *sac_dcs

# ball_in_cup catch
sb3_dbc/ball_in_cup-catch-dcs_easy-v0: *sac_dcs
sb3_dbc/ball_in_cup-catch-dcs_medium-v0: *sac_dcs
sb3_dbc/ball_in_cup-catch-dcs_hard-v0: *sac_dcs

# finger spin
sb3_dbc/finger-spin-dcs_easy-v0: *sac_dcs
sb3_dbc/finger-spin-dcs_medium-v0: *sac_dcs
sb3_dbc/finger-spin-dcs_hard-v0: *sac_dcs
