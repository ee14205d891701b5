"""Policies to compare on ewf-env, each acting only on observations.

=================  ==========================  ===============================================
name               class                       heading command (speed: V_c of Eqs. 17-18)
=================  ==========================  ===============================================
``ewf``            ``EWFExpert``               the paper's law, Eqs. 9-32 (the env's expert itself)
``constant``       ``ConstantWeightPolicy``    fixed-weight blend of r_form and r_CA (Refs. 9-10)
``switch``         ``ModeSwitchPolicy``        pure avoidance while a threat is in range (Ref. 8)
``formation``      ``FormationOnlyPolicy``     Eqs. 9-18 only, no avoidance (lower bound)
``apf``            ``PotentialFieldPolicy``    Khatib's attractive + repulsive potentials
``filter``         ``SafetyFilterPolicy``      ``ewf`` with its heading turned (<= 45 deg) to keep 7 m from neighbours
``cbf``            ``BarrierFilterPolicy``     ``ewf``'s velocity filtered by pairwise barriers (UAVs, obstacles)
``cbf_tight``      ``TightBarrierPolicy``      ``cbf`` on the law with half its look-ahead K (sooner recovery)
``cbf_gate``       ``GateBarrierPolicy``       ``cbf_tight`` with barriers that keep the narrowest gate open
``orca``           ``OrcaPolicy``              ``ewf``'s velocity, the nearest ORCA's half-planes permit
(not listed)       ``ResidualModelPolicy``     a trained SB3 PPO residual (residual mode only)
=================  ==========================  ===============================================

Every policy is ``Policy(env, **params)`` with ``act({agent: obs}) -> {agent: action}`` and
``act_batch(obs (N, D)) -> (N, 2) float32``. Run the scripted baselines in an env made with
``action_mode="absolute"`` (see ``baselines.base`` for why residual mode clips them toward the
expert):

    env = EWFFormationEnv("paper", action_mode="absolute")
    policy = make_policy("constant", env, weight=0.5)
    summary = ewf_env.analysis.paper.summarise(ewf_env.analysis.rollout.run_episode(env, policy.act, seed=0))
"""

from ewf_env.core.expert import EWFExpert

from .barrier import BarrierFilterPolicy, GateBarrierPolicy, TightBarrierPolicy
from .base import ObservationPolicy, Threats, sense_threats
from .learned import ResidualModelPolicy
from .orca import OrcaPolicy
from .potential_field import PotentialFieldPolicy
from .registry import POLICIES, make_policy
from .safety_filter import SafetyFilterPolicy
from .scripted import ConstantWeightPolicy, EWFPolicy, FormationOnlyPolicy, ModeSwitchPolicy

__all__ = [
    "POLICIES",
    "BarrierFilterPolicy",
    "ConstantWeightPolicy",
    "EWFExpert",
    "EWFPolicy",
    "FormationOnlyPolicy",
    "GateBarrierPolicy",
    "ModeSwitchPolicy",
    "ObservationPolicy",
    "OrcaPolicy",
    "PotentialFieldPolicy",
    "ResidualModelPolicy",
    "SafetyFilterPolicy",
    "Threats",
    "TightBarrierPolicy",
    "make_policy",
    "sense_threats",
]
