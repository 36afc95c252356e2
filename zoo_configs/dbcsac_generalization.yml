# Generalisation over backgrounds (the DBC paper's Figure "generalization"): train DBCSAC with simple
# distractors (ideal gas) and evaluate, during training, on natural video. rl_zoo3's evaluation curve
# (evaluations.npz, `sb3-dbc plot`) is then the zero-shot transfer curve; compare with dbcsac.yml's
# sb3_dbc/<task>-video-v0 runs trained on natural video.
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/walker-walk-ideal_gas-v0 -conf zoo_configs/dbcsac_generalization.yml
#
# eval_env_kwargs is an sb3-dbc key (rl_zoo3 itself has none in YAML): merged over env_kwargs for the evaluation
# env only. With no video files the evaluation background is the offline photo default; for the paper's setting
# add video_dir (Kinetics-400 driving_car), e.g. --eval-env-kwargs video_dir:"'/data/kinetics400/train/driving_car'"
# (merged over this entry's eval_env_kwargs). Other hyperparameters: as zoo_configs/dbcsac.yml.

sb3_dbc/cartpole-swingup-ideal_gas-v0: &dbcsac_ideal_gas_to_video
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
  transition_model: probabilistic
  objective_weight_decay: 1.0e-7
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2
  eval_env_kwargs:
    distractor: video
sb3_dbc/reacher-easy-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/cheetah-run-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/walker-walk-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/finger-spin-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/walker-stand-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/walker-run-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/hopper-stand-ideal_gas-v0: *dbcsac_ideal_gas_to_video
sb3_dbc/hopper-hop-ideal_gas-v0: *dbcsac_ideal_gas_to_video
