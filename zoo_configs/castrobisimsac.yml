# CastroBisimSAC: the bisimulation encoder of Castro (2020) with DBC's SAC (DBC paper, Section 6.3).
#
#   sb3-dbc train --algo castrobisimsac --env sb3_dbc/cheetah-run-video-v0 -conf zoo_configs/castrobisimsac.yml --seed 1
#
# Everything but the auxiliary objective is DBCSAC's, with zoo_configs/dbcsac.yml's values (the authors' run
# scripts): batch 128, learning rates 1e-3 (temperature 1e-4, Adam beta1 0.5), initial temperature 0.1, critic tau
# 0.01, encoder tau 0.05, target/actor updates every 2nd step, discount 0.99, hidden 1024, latent 50, 1000 random
# steps, 1e6 transitions of replay (FrameStackReplayBuffer). Same keys (tasks x distractor settings), same env
# (84x84 RGB, 3 stacked frames, action repeat 2) and budget (n_timesteps = agent steps; 500k = 1M env steps) as
# zoo_configs/dbcsac.yml, so `sb3-dbc plot -f logs --algos dbcsac castrobisimsac ...` compares like with like.
# The distractor comes from the id: -v0 none, -ideal_gas-v0 simple distractors, -video-v0 natural video
# (see zoo_configs/dbcsac.yml for the video files).
# psi: one hidden layer, 729 wide (the DBC paper), on the concatenated pair of latents; regressed on every ordered
# pair of the batch onto |r_i - r_j| + gamma * psi_target(target latents of the next observations). psi_target is
# averaged at encoder_tau's rate (psi_tau 0.05; psi_tau 1.0 gives Castro's periodic hard copy).

sb3_dbc/cartpole-swingup-v0: &castrobisimsac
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
  psi_hidden: 729
  psi_tau: 0.05
  psi_pairs: all
  objective_weight_decay: 1.0e-7
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2

# cartpole swingup
sb3_dbc/cartpole-swingup-ideal_gas-v0: *castrobisimsac
sb3_dbc/cartpole-swingup-video-v0: *castrobisimsac

# reacher easy
sb3_dbc/reacher-easy-v0: *castrobisimsac
sb3_dbc/reacher-easy-ideal_gas-v0: *castrobisimsac
sb3_dbc/reacher-easy-video-v0: *castrobisimsac

# cheetah run
sb3_dbc/cheetah-run-v0: *castrobisimsac
sb3_dbc/cheetah-run-ideal_gas-v0: *castrobisimsac
sb3_dbc/cheetah-run-video-v0: *castrobisimsac

# walker walk
sb3_dbc/walker-walk-v0: *castrobisimsac
sb3_dbc/walker-walk-ideal_gas-v0: *castrobisimsac
sb3_dbc/walker-walk-video-v0: *castrobisimsac

# ball in cup catch
sb3_dbc/ball_in_cup-catch-v0: *castrobisimsac
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *castrobisimsac
sb3_dbc/ball_in_cup-catch-video-v0: *castrobisimsac

# finger spin
sb3_dbc/finger-spin-v0: *castrobisimsac
sb3_dbc/finger-spin-ideal_gas-v0: *castrobisimsac
sb3_dbc/finger-spin-video-v0: *castrobisimsac

# walker stand
sb3_dbc/walker-stand-v0: *castrobisimsac
sb3_dbc/walker-stand-ideal_gas-v0: *castrobisimsac
sb3_dbc/walker-stand-video-v0: *castrobisimsac

# walker run
sb3_dbc/walker-run-v0: *castrobisimsac
sb3_dbc/walker-run-ideal_gas-v0: *castrobisimsac
sb3_dbc/walker-run-video-v0: *castrobisimsac

# hopper stand
sb3_dbc/hopper-stand-v0: *castrobisimsac
sb3_dbc/hopper-stand-ideal_gas-v0: *castrobisimsac
sb3_dbc/hopper-stand-video-v0: *castrobisimsac

# hopper hop
sb3_dbc/hopper-hop-v0: *castrobisimsac
sb3_dbc/hopper-hop-ideal_gas-v0: *castrobisimsac
sb3_dbc/hopper-hop-video-v0: *castrobisimsac
