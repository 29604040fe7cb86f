"""The faces: one engine (:mod:`~envs.faces.engine`, the rules, every robot of many houses at once)
behind three interfaces: the Gymnasium single-robot env (:mod:`~envs.faces.single`), the PettingZoo
parallel env (:mod:`~envs.faces.parallel`) and the batched Gymnasium vector env
(:mod:`~envs.faces.batched`). Helpers every face shares are in :mod:`~envs.faces.common`.

Builds on every other layer of :mod:`envs`; nothing in :mod:`envs` imports it but the package's
own ``__init__`` (the public constructors).
"""
