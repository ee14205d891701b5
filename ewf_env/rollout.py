"""Moved to ``ewf_env.analysis.rollout``; this path keeps old imports working."""

from .analysis.rollout import *  # noqa: F403
