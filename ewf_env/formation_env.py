"""Moved to ``ewf_env.core.formation_env``; this path keeps old imports working."""

from .core.formation_env import *  # noqa: F403
