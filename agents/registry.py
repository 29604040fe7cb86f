"""``load_agent(spec)``: turn an ``--agent`` argument into an agent object.

A spec is one of

- a registered name: ``oracle``, ``random``, ``forward``, ``turn-at-wall``, ``follownet``,
  ``no-attention`` (DQN, :mod:`agents.follownet`), ``follownet-il``, ``no-attention-il`` and their
  ``-norule`` variants without the deadlock rule (imitation, :mod:`agents.imitation`); the trained
  ones import torch only when asked;
- ``path/to/model.pt``: a checkpoint written by ``agents.train`` (acting epsilon-greedy like the
  registered DQN agents) or by ``agents.imitate`` (greedy; the architecture comes from the file); its
  name is the file's stem, or for the trainer's ``<run>/model*.pt`` the run folder's name before
  it (``follownet-paper-train-v0-s0``), so that two runs' results never share a folder;
- ``path/to/file.py:Name``: ``Name`` from a Python file (loaded as a fresh module);
- ``package.module:name``: ``name`` from an importable module.

``Name`` is a class built with no arguments, a factory function returning an agent, or an agent
object itself. When the class or factory accepts a ``seed`` keyword it is given the ``seed``
passed to :func:`load_agent` (if any). The result must have callable ``reset`` and ``act``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import re
import sys
import sysconfig
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["REGISTERED", "AgentSpecError", "agent_name", "load_agent"]


class AgentSpecError(ValueError):
    """An ``--agent`` spec that cannot be turned into an agent; the message names the spec."""


def _oracle() -> Callable[..., Any]:
    from agents.oracle import OracleAgent

    return OracleAgent


def _baseline(name: str) -> Callable[[], Callable[..., Any]]:
    def get() -> Callable[..., Any]:
        from agents import baselines

        return getattr(baselines, name)

    return get


def _follownet(attribute: str) -> Callable[[], Callable[..., Any]]:
    def get() -> Callable[..., Any]:
        try:
            module = importlib.import_module("agents.follownet")
        except ImportError as error:
            raise AgentSpecError(f"agent {attribute!r} needs agents.follownet, which failed to import: {error}") from None
        checkpoint = module.shipped_checkpoint(attribute.replace("_", "-"))
        directory = Path(getattr(module, "CHECKPOINT_DIR", Path(module.__file__).parent / "checkpoints"))
        if not (directory / checkpoint).exists():
            raise AgentSpecError(
                f"agent {attribute.replace('_', '-')!r}: checkpoint {directory / checkpoint} is missing "
                "(train one with `python -m agents.train`, or pass path/to/file.py:Name)"
            )
        return getattr(module, attribute)

    return get


def _imitation(attribute: str, agent: str) -> Callable[[], Callable[..., Any]]:
    def get() -> Callable[..., Any]:
        from agents import imitation
        from agents.follownet import CHECKPOINT_DIR

        checkpoint = CHECKPOINT_DIR / imitation.il_checkpoint_file(agent, 0)
        if not checkpoint.exists():
            raise AgentSpecError(f"agent {agent!r}: checkpoint {checkpoint} is missing (train one with "
                                 "`python -m agents.imitate`, or pass path/to/model.pt)")
        return getattr(imitation, attribute)

    return get


#: Registered name -> a function returning the class or factory (imports lazily).
REGISTERED: dict[str, Callable[[], Callable[..., Any]]] = {
    "oracle": _oracle,
    "random": _baseline("RandomAgent"),
    "forward": _baseline("ForwardAgent"),
    "turn-at-wall": _baseline("TurnAtWallAgent"),
    "follownet": _follownet("follownet"),
    "no-attention": _follownet("no_attention"),
    "follownet-il": _imitation("follownet_il", "follownet-il"),
    "no-attention-il": _imitation("no_attention_il", "no-attention-il"),
    "follownet-il-norule": _imitation("follownet_il_norule", "follownet-il"),
    "no-attention-il-norule": _imitation("no_attention_il_norule", "no-attention-il"),
}


def _accepts_seed(factory: Callable[..., Any]) -> bool:
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False
    return "seed" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _library_folders() -> tuple[str, ...]:
    """Folders of installed code (the standard library, site-packages): not the user's code."""
    paths = sysconfig.get_paths()
    return tuple(os.path.normcase(os.path.abspath(paths[key])) + os.sep
                 for key in ("stdlib", "platstdlib", "purelib", "platlib") if paths.get(key))


def where_raised(error: BaseException) -> str:
    """``file.py:LINE in func``: where in the user's code ``error`` was raised, or ``""``.

    The innermost frame of its traceback outside this module, the import machinery
    (``<frozen importlib._bootstrap>``) and installed libraries (the standard library,
    site-packages); the innermost frame outside this module when every frame is a library's. The
    path is relative to the working folder when it lies inside it. A ``SyntaxError`` names its file
    and line itself (``file.py:LINE``).
    """
    if isinstance(error, SyntaxError) and error.filename:
        return f"{_shown_path(error.filename)}:{error.lineno}"
    frames = [frame for frame in traceback.extract_tb(error.__traceback__)
              if frame.filename != __file__ and not frame.filename.startswith("<")]
    libraries = _library_folders()
    users = [frame for frame in frames
             if not os.path.normcase(os.path.abspath(frame.filename)).startswith(libraries)]
    frames = users or frames
    if not frames:
        return ""
    frame = frames[-1]
    return f"{_shown_path(frame.filename)}:{frame.lineno} in {frame.name}"


def _shown_path(path: str) -> str:
    """``path`` relative to the working folder when it lies inside it, else as it is."""
    try:
        relative = os.path.relpath(path)
    except ValueError:  # another drive (Windows)
        return path
    return path if relative.startswith("..") else relative


def _user_frame(error: BaseException) -> str:
    """`` (at file.py:LINE in func)`` (:func:`where_raised`), or empty."""
    where = where_raised(error)
    return f" (at {where})" if where else ""


def _import_file(path: Path, spec: str) -> Any:
    """Execute ``path`` as a fresh module, as ``python path`` would run it.

    While the file runs, its folder is the first entry of ``sys.path``, so that it can import the
    modules beside it (``import my_helper`` for ``my_helper.py`` in the same folder) whatever the
    current folder is; that entry is removed afterwards (the modules it imported stay imported).
    An error raised by the file becomes an :class:`AgentSpecError` naming the spec and the file's
    line that raised it, chained to the original error (its traceback is kept).
    """
    if not path.is_file():
        raise AgentSpecError(f"agent spec {spec!r}: no such file {path}")
    module_name = "_agent_" + re.sub(r"\W", "_", str(path.resolve()))
    loader_spec = importlib.util.spec_from_file_location(module_name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise AgentSpecError(f"agent spec {spec!r}: cannot load {path} as Python")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[module_name] = module
    folder = str(path.resolve().parent)
    sys.path.insert(0, folder)
    try:
        loader_spec.loader.exec_module(module)
    except Exception as error:
        del sys.modules[module_name]
        raise AgentSpecError(f"agent spec {spec!r}: importing {path} failed{_user_frame(error)}: "
                             f"{type(error).__name__}: {error}") from error
    finally:
        if folder in sys.path:  # the file may have removed it itself
            sys.path.remove(folder)  # the first occurrence: the entry inserted above
    return module


def _is_checkpoint(spec: str) -> bool:
    """``path/to/model.pt``: a checkpoint spec."""
    return spec.endswith(".pt") and ":" not in spec


def _is_path(where: str) -> bool:
    """The part before ``:`` names a Python file (``path/to/file.py``), not a module (``package.module``)."""
    return where.endswith(".py") or "/" in where or "\\" in where


def _resolve(spec: str) -> tuple[Any, str]:
    """The class/factory/object named by ``spec`` and the agent's default name."""
    if spec in REGISTERED:
        return REGISTERED[spec](), spec
    if _is_checkpoint(spec):
        path = Path(spec)
        if not path.is_file():
            raise AgentSpecError(f"agent spec {spec!r}: no such checkpoint file {path}")

        # Not the architecture's name: results/runs/<name>/ stays apart from the shipped agent's.
        name = path.stem if not path.stem.startswith("model") else f"{path.resolve().parent.name}-{path.stem}"
        name = name.removesuffix("-model")

        def checkpoint_agent(seed: int = 0) -> Any:
            from agents.follownet import FollowNetAgent
            from agents.imitation import RecurrentAgent, is_il_checkpoint

            try:
                if is_il_checkpoint(path):
                    agent = RecurrentAgent(path, shipped_vocabulary=True)
                else:
                    agent = FollowNetAgent(path, shipped_vocabulary=True, seed=seed)
            except Exception as error:
                raise AgentSpecError(f"agent spec {spec!r}: {path} is not a checkpoint written by agents.train or "
                                     f"agents.imitate that loads here ({type(error).__name__}: {error})") from error
            agent.name = name
            return agent

        return checkpoint_agent, name
    if ":" not in spec:
        raise AgentSpecError(
            f"unknown agent {spec!r}: use one of {', '.join(REGISTERED)}, path/to/model.pt, path/to/file.py:Name or "
            "package.module:name"
        )
    where, _, attribute = spec.rpartition(":")
    if not attribute or not where:
        raise AgentSpecError(f"agent spec {spec!r}: expected path/to/file.py:Name or package.module:name")
    if _is_path(where):
        module = _import_file(Path(where), spec)
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as error:
            raise AgentSpecError(f"agent spec {spec!r}: cannot import module {where!r}: {error}") from error
    if not hasattr(module, attribute):
        raise AgentSpecError(f"agent spec {spec!r}: {where} has no attribute {attribute!r}")
    return getattr(module, attribute), attribute


def agent_fingerprint(spec: str) -> str | None:
    """``sha256:<16 hex>`` of what ``spec`` loads the agent from: the checkpoint file, the Python file of
    ``path/to/file.py:Name``, or the source file of ``package.module:name``; None for a registered name
    (the package's ``version`` names it) and when the module has no source file. Two runs whose
    fingerprints differ ran different code or weights, though their agents may share a name."""
    if not isinstance(spec, str) or spec in REGISTERED:
        return None
    if _is_checkpoint(spec):
        path: Path | None = Path(spec)
    else:
        where = spec.rpartition(":")[0]
        if _is_path(where):
            path = Path(where)
        else:
            try:
                found = importlib.util.find_spec(where)
            except (ImportError, ValueError):
                return None
            path = Path(found.origin) if found is not None and found.origin and found.has_location else None
    if path is None or not path.is_file():
        return None
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return "sha256:" + digest.hexdigest()[:16]


def agent_name(agent: Any, default: str = "agent") -> str:
    """A file-system-safe name: the agent's ``name`` attribute, else ``default``."""
    name = getattr(agent, "name", None)
    name = name if isinstance(name, str) and name else default
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-") or "agent"


def load_agent(spec: str, seed: int | None = None) -> Any:
    """Build the agent named by ``spec`` (see the module docstring).

    The returned agent has a ``name`` attribute (set from the registered name or ``Name`` when it
    has none). Raises :class:`AgentSpecError` naming the spec when it cannot be built.
    """
    target, default_name = _resolve(spec)
    if hasattr(target, "reset") and hasattr(target, "act") and not inspect.isclass(target):
        agent = target
    elif callable(target):
        kwargs = {"seed": int(seed)} if seed is not None and _accepts_seed(target) else {}
        try:
            agent = target(**kwargs)
        except AgentSpecError:
            raise
        except Exception as error:
            raise AgentSpecError(f"agent spec {spec!r}: building it failed{_user_frame(error)}: "
                                 f"{type(error).__name__}: {error}") from error
    else:
        raise AgentSpecError(f"agent spec {spec!r}: {default_name} is neither a class, a factory nor an agent")
    for method in ("reset", "act"):
        if not callable(getattr(agent, method, None)):
            raise AgentSpecError(f"agent spec {spec!r}: the agent has no callable {method}() (see agents/base.py)")
    name = agent_name(agent, default_name)
    if spec in REGISTERED:
        name = spec
    try:
        agent.name = name
    except AttributeError:
        pass
    return agent
