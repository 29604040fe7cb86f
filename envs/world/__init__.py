"""The world layer: houses as data (:mod:`~envs.world.house`), the semantic catalog, the procedural
generator, shortest paths on the grid (:mod:`~envs.world.paths`), and what a robot sees (the ray
caster :mod:`~envs.world.render`, the precomputed view tables :mod:`~envs.world.views`, top-down
pictures :mod:`~envs.world.topdown`).

It imports nothing else of the project: language, tasks and faces build on it.
"""
