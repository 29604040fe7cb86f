"""The task layer: episodes and splits as data (:mod:`~envs.tasks.episodes`), the registered splits'
table and how each is built (:mod:`~envs.tasks.splits`), and their registration with Gymnasium and
PettingZoo (:mod:`~envs.tasks.registration`).

Builds on :mod:`envs.world` and :mod:`envs.language`.
"""
