"""Moved to ``ewf_env.core.scenario``; this path keeps old imports working."""

from .core.scenario import *  # noqa: F403
