# DrQ + bisimulation: DrQ as published (zoo_configs/drq.yml, every key of it) with DBC's objective on top (DBCSAC:
# latent dynamics, reward decoder and the bisimulation loss, bisim_coef 0.5, a probabilistic transition model), on
# the PlaNet benchmark's tasks with its action repeats and budget.
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/cartpole-swingup-video-v0 -conf zoo_configs/drq_bisim.yml --seed 1
#
# DBC's target as published asks the latent's L1 distances for max |r_i - r_j| / (1 - c): 800 at cartpole's action
# repeat 8 with c = gamma = 0.99, where DrQ's tanh latent (50 dims in [-1, 1]) reaches 100 at most
# (benchmarks/bisim_scale.py: about 70 times the latent's starting scale). Three variants bring it within reach
# (sb3_dbc.experiments.methods.METHODS drq_bisim_*, with their reasons); this file sets the first:
#   - bisim_discount 0.5: the fixed point is at most 2 * max |r_i - r_j| (16 here);
#   - -params bisim_discount:None bisim_reward_norm:"'running'": reward gaps over a running reward scale, weighted
#     by 1 - c (Ferns et al.'s metric), so the fixed point is the normalised reward range;
#   - -params bisim_discount:None bisim_reward_norm:"'running'" bisim_distance:"'simsr'": SimSR's cosine distance
#     (at most 2) with those rewards.
# Which one the study keeps is chosen on the training clips only (benchmarks/bisim_vs_drq.py --stage selection,
# docs/results/bisim_vs_drq/selection.json); until that choice is in, bisim_discount 0.5 stands here as the project's
# best bisimulation setting so far (the invariance study and the PlaNet grid, with random shift).
#
# Budget: n_timesteps counts agent steps; the PlaNet benchmark's 100k environment steps are 100000 / action repeat.

# cartpole swingup (action repeat 8)
sb3_dbc/cartpole-swingup-v0: &drq_bisim_ar8
  n_timesteps: 12500
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  bisim_coef: 0.5
  transition_model: probabilistic
  bisim_discount: 0.5
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 8
sb3_dbc/cartpole-swingup-ideal_gas-v0: *drq_bisim_ar8
sb3_dbc/cartpole-swingup-video-v0: *drq_bisim_ar8

# ball_in_cup catch (action repeat 4)
sb3_dbc/ball_in_cup-catch-v0: &drq_bisim_ar4
  n_timesteps: 25000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  bisim_coef: 0.5
  transition_model: probabilistic
  bisim_discount: 0.5
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 4
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *drq_bisim_ar4
sb3_dbc/ball_in_cup-catch-video-v0: *drq_bisim_ar4

# reacher easy (action repeat 4)
sb3_dbc/reacher-easy-v0: *drq_bisim_ar4
sb3_dbc/reacher-easy-ideal_gas-v0: *drq_bisim_ar4
sb3_dbc/reacher-easy-video-v0: *drq_bisim_ar4

# cheetah run (action repeat 4)
sb3_dbc/cheetah-run-v0: *drq_bisim_ar4
sb3_dbc/cheetah-run-ideal_gas-v0: *drq_bisim_ar4
sb3_dbc/cheetah-run-video-v0: *drq_bisim_ar4

# walker walk (action repeat 2)
sb3_dbc/walker-walk-v0: &drq_bisim_ar2
  n_timesteps: 50000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  bisim_coef: 0.5
  transition_model: probabilistic
  bisim_discount: 0.5
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2
sb3_dbc/walker-walk-ideal_gas-v0: *drq_bisim_ar2
sb3_dbc/walker-walk-video-v0: *drq_bisim_ar2

# finger spin (action repeat 2)
sb3_dbc/finger-spin-v0: *drq_bisim_ar2
sb3_dbc/finger-spin-ideal_gas-v0: *drq_bisim_ar2
sb3_dbc/finger-spin-video-v0: *drq_bisim_ar2
