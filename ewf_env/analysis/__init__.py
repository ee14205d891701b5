"""Research tooling on top of the env: episodes and trajectories (``rollout``), the paper's
reproduction (``paper``: ``python -m ewf_env.paper``), its figures (``figures``, matplotlib) and the
reading comparison (``readings``: ``python -m ewf_env.analysis.readings``)."""
