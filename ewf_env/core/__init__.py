"""The environment: scenario, pybullet world, sensing, observation, rewards, the ParallelEnv and
its views.

- ``scenario``: the ``Scenario`` record in typed parts, validation (``ScenarioError``), loading
  (package data); ``parts``: records of typed parts read flat (``Scenario``, ``TrainConfig``);
- ``world``: the only module that imports pybullet (bodies, contacts, rays, camera);
- ``sensing``: ray hits -> one threat point per sensed obstacle (numpy);
- ``observation``: the observation layouts (inertial, body), their Box, encode/decode (numpy);
- ``rewards``: the reward terms and profiles (numpy); ``outcome``: the one success definition;
- ``actions``: action validation and the action -> (heading, speed) command map (numpy);
- ``formation_env``: ``EWFFormationEnv``, the PettingZoo ParallelEnv composing the above;
- ``single_agent``: the Gymnasium view (one UAV learns, the others fly the expert);
- ``wrappers``: PettingZoo wrappers (``ActionRepeat``, ...) and ``FormationEnvFactory``;
- ``policy`` / ``expert``: policies on observations, ``EWFExpert`` (the law as a policy);
- ``render``: top-down frames; ``video``: frames -> MP4/GIF.

Nothing here imports Stable-Baselines3 (a test checks).
"""
