# The DBC paper's comparison at its scale, for a GPU cluster (docs/sweeps.md): DBCSAC and the "SAC" baseline (the
# same encoder, no auxiliary loss) on the natural-video tasks, 10 seeds per curve, 500k agent steps (1M environment
# steps at action repeat 2), the configs' paper settings (zoo_configs/dbcsac.yml, zoo_configs/encodersac.yml).
# 2 methods x 4 tasks x 10 seeds = 80 runs; each run reserves one GPU quarter and 4 CPUs:
#
#   ray start --head --port=6379                       # on the head node, then on each other node:
#   ray start --address=HEAD_IP:6379
#   sb3-dbc sweep zoo_configs/sweeps/paper.yml --address auto --cpus-per-run 4 --gpus-per-run 0.25 \
#       --checkpoint-freq 50000 --output /shared/sweeps/paper
#
# With --checkpoint-freq a run whose node dies continues from its newest checkpoint (on a file system the nodes
# share); the evaluation follows the authors (every 5000 agent steps, 20 episodes).
methods:
  dbcsac:
    config: ../dbcsac.yml
  encodersac:
    config: ../encodersac.yml
envs:
  sb3_dbc/cheetah-run-video-v0:
  sb3_dbc/walker-walk-video-v0:
  sb3_dbc/reacher-easy-video-v0:
  sb3_dbc/finger-spin-video-v0:
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
n_timesteps: 500000
eval_freq: 5000
eval_episodes: 20
