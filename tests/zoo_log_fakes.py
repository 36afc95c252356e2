"""rl_zoo3-style run folders written by hand, for the tests of sb3_dbc.zoo_logs and sb3_dbc.plotting."""

from collections import OrderedDict

import numpy as np
import yaml

from sb3_dbc.zoo_logs import env_folder_name


def write_run(
    log_folder,
    algo,
    env_id,
    run_id,
    timesteps,
    results,
    env_kwargs=None,
    seed=0,
    monitor_rows=None,
):
    """Write one run the way rl_zoo3 does: evaluations.npz, <env>/config.yml and args.yml (yaml.dump of OrderedDict)."""
    name = env_folder_name(env_id)
    run = log_folder / algo / f"{name}_{run_id}"
    (run / name).mkdir(parents=True)
    if timesteps is not None:
        np.savez(run / "evaluations.npz", timesteps=np.asarray(timesteps), results=np.asarray(results, dtype=float))
    config = OrderedDict([("n_timesteps", int(timesteps[-1]) if timesteps is not None else 0), ("policy", "CnnPolicy")])
    if env_kwargs is not None:
        config["env_kwargs"] = env_kwargs
    with open(run / name / "config.yml", "w") as file:
        yaml.dump(config, file)
    with open(run / name / "args.yml", "w") as file:
        yaml.dump(OrderedDict([("env", env_id), ("env_kwargs", None), ("seed", seed)]), file)
    if monitor_rows is not None:
        with open(run / "0.monitor.csv", "w") as file:
            file.write('#{"t_start": 0.0, "env_id": "x"}\nr,l,t\n')
            for r, length, t in monitor_rows:
                file.write(f"{r},{length},{t}\n")
    return run
