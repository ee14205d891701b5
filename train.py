#!/usr/bin/env python
"""Train a residual policy on top of the EWF expert: ``python train.py --help``.

The program is ``ewf_env/training/cli.py`` (its docstring: what it does, what it writes, how to
resume); installed, it is also ``ewf-train`` and ``python -m ewf_env.training``.

    python train.py --tier hard --n-uavs 10 --envs 4 --subproc 2 --timesteps 2000000 --out runs/hard
    python train.py --resume runs/hard       # after Ctrl-C, a kill or a crash: finish the run
"""

from ewf_env.training.cli import TrainConfig, env_overrides, main, parse_args, resolved_config

__all__ = ["TrainConfig", "env_overrides", "main", "parse_args", "resolved_config"]

if __name__ == "__main__":
    raise SystemExit(main())
