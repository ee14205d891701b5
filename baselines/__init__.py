"""Policies to compare on ewf-env. For now the EWF expert (the paper's law, on observations only);
constant weighting, mode switching, potential fields and learned residuals are to come."""

from ewf_env.expert import EWFExpert

__all__ = ["EWFExpert"]
