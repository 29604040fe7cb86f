"""Registration of every split with Gymnasium and PettingZoo (called by ``import envs``).

After ``import envs``:

- ``gymnasium.make("FollowNet/<split>")``: one robot alone in a house (:class:`envs.faces.single.FollowNetEnv`),
  registered with ``max_episode_steps`` = the split's step limit (what the env truncates at; pass
  ``step_limit=n`` for a shorter limit inside the env, see :mod:`envs.faces.single`);
- ``pettingzoo.make("parallel", "FollowNet/<split>", robots=N)``: the ParallelEnv of
  :mod:`envs.faces.parallel`; ``pettingzoo.make("aec", "FollowNet/<split>")``: its AEC version with
  PettingZoo's standard wrappers. ``envs.make(...)`` is the same call.

Registration is cheap: it reads only the split table's rows (``envs.tasks.splits.list_splits``, ``split_row``:
names and step limits); a split's houses, directions and views are loaded when an environment is made.
"""

from __future__ import annotations

NAMESPACE = "FollowNet"


def env_id(split: str) -> str:
    """The registry id of a split: ``"FollowNet/<split>"``."""
    return f"{NAMESPACE}/{split}"


def register_all() -> list[str]:
    """Register every split of the table (idempotent); returns the ids registered."""
    import gymnasium

    try:
        from envs.tasks.splits import list_splits, split_row

        names = list_splits()
        step_limits = {name: int(split_row(name)["step_limit"]) for name in names}
    except (ImportError, FileNotFoundError):  # the split table is not there (partial checkout)
        return []
    try:
        from pettingzoo.env_registry.registration import aec_registry, parallel_registry
        from pettingzoo.env_registry.registration import register as pz_register
    except ImportError:  # pettingzoo < 1.28 has no registry
        pz_register = None
    ids = []
    for name in names:
        gid = env_id(name)
        if gid not in gymnasium.registry:
            gymnasium.register(id=gid, entry_point="envs.faces.single:FollowNetEnv", kwargs={"split": name},
                               max_episode_steps=step_limits[name], disable_env_checker=False)
        if pz_register is not None:
            if gid not in parallel_registry:
                pz_register("parallel", gid, entry_point="envs.faces.parallel:parallel_env", kwargs={"split": name})
            if gid not in aec_registry:
                pz_register("aec", gid, entry_point="envs.faces.parallel:env", kwargs={"split": name})
        ids.append(gid)
    return ids
