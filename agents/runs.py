"""What the trainers here share (:mod:`agents.train`, :mod:`agents.imitate`): options as flags, the
random state, the log, the progress bar and the resumable state.

- **Flags**: :func:`dataclass_parser` makes one command-line flag per field of an options dataclass
  (``--total-steps`` for ``total_steps``, help from the field's ``metadata["help"]``, booleans as
  ``--x`` / ``--no-x``); ``--help`` shows every default (:class:`HelpFormatter`).
- **Random state**: :func:`rng_state` is a numpy Generator's state as plain ints, which
  ``torch.load(..., weights_only=True)`` reads back; :func:`restore_rng` puts it back.
- **Logs**: :class:`Logger` writes ``<out>/metrics.csv`` in long format (``env_step, updates,
  wall_time, key, value``) with CleanRL's namespaced keys (``charts/SPS``, ``losses/td_loss``,
  ``eval/full_success``, ...), and TensorBoard too when it is installed; a resumed run cuts the CSV
  back to its checkpoint's length.
- **Resume**: a resumable run is ``<out>/state.pt`` (weights-only loadable), optionally with
  ``<out>/replay.npz`` beside it, written atomically (:func:`save_state`). Resuming reads the state
  through one loader that refuses what is not a whole state of the trainer's format
  (:func:`load_training_state`), refuses options that cannot change (:func:`check_options`) and a
  replay file of another checkpoint (:func:`check_replay_pair`), then restores the networks, the
  optimiser and the random state (:func:`restore`) and the replay (:func:`restore_replay`). Every
  refusal is a :class:`ResumeRefused` naming the file, raised before anything in ``<out>`` is
  written.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from collections.abc import Collection
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm


# ------------------------------------------------------------------------------------------- flags
class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` shows each option's default: the flag itself for a boolean (``--resume`` or
    ``--no-resume``), none for an empty string, whose help says what it stands for."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default == "" or action.help is None:
            return action.help
        if isinstance(action, argparse.BooleanOptionalAction):
            return f"{action.help} (default: {action.option_strings[0 if action.default else 1]})"
        return super()._get_help_string(action)


def dataclass_parser(cls: type, prog: str, description: str) -> argparse.ArgumentParser:
    """An argparse parser with one flag per field of the dataclass ``cls`` (``--total-steps`` for
    ``total_steps``; help from each field's ``metadata["help"]``; booleans as ``--x`` / ``--no-x``)."""
    parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)
    for f in fields(cls):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=f.metadata["help"])
        else:
            kind = {"int": int, "float": float, "str": str}[f.type if isinstance(f.type, str) else f.type.__name__]
            parser.add_argument(flag, type=kind, default=f.default, help=f.metadata["help"])
    return parser


def flag(name: str, value: Any) -> str:
    """The command-line form of option ``name`` set to ``value`` (``--seed 3``, ``--no-prefixes``)."""
    dashed = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        return dashed if value else "--no-" + name.replace("_", "-")
    return f"{dashed} {value!r}"


# ------------------------------------------------------------------------------------ random state
def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The Generator's state as plain ints and strings (``torch.load(..., weights_only=True)`` reads it)."""
    state = rng.bit_generator.state
    return {"bit_generator": state["bit_generator"], "state": {k: int(v) for k, v in state["state"].items()},
            "has_uint32": int(state["has_uint32"]), "uinteger": int(state["uinteger"])}


def restore_rng(rng: np.random.Generator, state: dict[str, Any]) -> None:
    """Put back a state of :func:`rng_state` (``ValueError`` when it is another bit generator's)."""
    rng.bit_generator.state = state


# -------------------------------------------------------------------------------------------- logs
class Logger:
    """CSV (long format) plus optional TensorBoard; the CSV can be cut back to a checkpoint's length."""

    COLUMNS = ("env_step", "updates", "wall_time", "key", "value")

    def __init__(self, out: Path, truncate_to: int | None, tensorboard: bool) -> None:
        self.path = out / "metrics.csv"
        if self.path.exists():  # resumed: cut back to the checkpoint's rows; a fresh run starts a fresh file
            with open(self.path, "r+b") as fh:
                fh.truncate(truncate_to or 0)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.file = open(self.path, "a", newline="")  # noqa: SIM115  (open for the run, closed by close())
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(self.COLUMNS)
            self.file.flush()
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter  # optional, and slow to import

                self.tb = SummaryWriter(str(out / "tb"))
            except Exception:  # noqa: BLE001  (TensorBoard is optional: whatever fails, log the CSV alone)
                self.tb = None

    def log(self, env_step: int, updates: int, values: dict[str, float]) -> None:
        """One row per key of ``values``, at ``env_step`` after ``updates`` updates."""
        now = time.time()
        for key, value in values.items():
            self.writer.writerow((env_step, updates, f"{now:.3f}", key, f"{value:.6g}"))
            if self.tb is not None:
                self.tb.add_scalar(key, value, env_step)
        self.file.flush()

    def tell(self) -> int:
        """Bytes of the CSV so far (what a checkpoint records, to cut the file back to on resume)."""
        self.file.flush()
        return self.file.tell()

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


class _NoBar:
    """What :func:`progress_bar` returns when the bar is off: takes the same calls, shows nothing."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        pass

    def set_postfix_str(self, *args: Any, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(show: bool, **options: Any) -> Any:
    """A tqdm bar with ``options`` when ``show``, else one that shows nothing (so loops need no ``if``)."""
    return tqdm(**options) if show else _NoBar()


# ------------------------------------------------------------------------------------------ resume
class ResumeRefused(ValueError):
    """The run saved in ``--out`` is not one this run can continue. Raised before anything in
    ``--out`` is written, so that a command line can print it as one ``error:`` line."""


def one_line(error: BaseException) -> str:
    """``TypeName: its message's first sentence``, for a one-line refusal (not the advice of torch's
    weights-only refusal to load the file with ``weights_only=False``)."""
    kind = type(error).__name__
    kind = f"{type(error).__module__}.{kind}" if kind == "error" else kind  # struct.error, zlib.error
    text = str(error).strip().split("\n")[0].split(". ")[0].rstrip(".")
    return f"{kind}: {text}" if text else kind


def brief(error: BaseException, limit: int = 300) -> str:
    """``TypeName: message`` on one line, cut to about ``limit`` characters (torch's state-dict errors
    list every mismatched tensor over many lines)."""
    text = " ".join(str(error).split())
    text = text if len(text) <= limit else text[:limit].rsplit(" ", 1)[0] + " ..."
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def load_training_state(path: Path, expected_format: str, keys: dict[str, type]) -> dict[str, Any]:
    """The training state saved at ``path`` (an ``<out>/state.pt`` of ``expected_format``, holding each of
    ``keys`` with its type); :class:`ResumeRefused` naming the file when it cannot be read as one or
    is not one."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as error:
        raise ResumeRefused(f"cannot read {path}: {error.strerror or error}") from error
    except Exception as error:  # other bytes fail in many ways: EOFError, struct.error, ...
        raise ResumeRefused(f"{path} is not a training state (torch.load cannot read it: {one_line(error)})") from error
    if not isinstance(state, dict):
        raise ResumeRefused(f"{path} is not a training state (it holds a {type(state).__name__})")
    if state.get("format") != expected_format:
        raise ResumeRefused(f"{path} is not a training state (format {state.get('format')!r})")
    wrong = [f"{key!r} ({'missing' if key not in state else type(state[key]).__name__ + ', not ' + kind.__name__})"
             for key, kind in keys.items()
             if not isinstance(state.get(key), kind) or (kind is int and isinstance(state[key], bool))]
    if wrong:
        raise ResumeRefused(f"{path} is not a whole training state: {', '.join(wrong)}; restore it from the run's "
                            "last checkpoint, or start afresh")
    return state


def saved_options(saved: dict[str, Any], cls: type) -> dict[str, Any]:
    """The options a state was written with, one per field of the options dataclass ``cls``: those
    missing from an older state count as their defaults."""
    return {f.name: saved.get(f.name, f.default) for f in fields(cls)}


def check_options(old: dict[str, Any], new: dict[str, Any], state_path: Path, resumable: Collection[str],
                  quiet: Collection[str], resolved: dict[str, tuple[Any, Any]] | None = None) -> list[str]:
    """Compare the options a state was written with (``old``) to this run's (``new``); returns
    ``name: old -> new`` for each changed option outside ``quiet`` (how a run is executed and shown).

    A changed option outside ``resumable`` is refused (:class:`ResumeRefused` naming every such
    option, old and new). ``resolved`` maps an option whose ``0`` stands for a default to what its old
    and new values stand for: those are compared, so that ``0`` and the value it stands for agree,
    and a ``0`` is shown with it (``--houses 0 (= 16)``).
    """
    resolved = resolved or {}
    differs = {name: old[name] != new[name] for name in old}
    shown: dict[str, dict[str, str]] = {"old": {}, "new": {}}
    for name, (old_value, new_value) in resolved.items():
        differs[name] = old_value != new_value  # the same env either way is not a change
        for side, values, value in (("old", old, old_value), ("new", new, new_value)):
            if values[name] == 0:
                shown[side][name] = f" (= {value})"
    refused = [f"{flag(name, old[name])}{shown['old'].get(name, '')} (this run: "
               f"{flag(name, new[name])}{shown['new'].get(name, '')})"
               for name in old if name not in resumable and differs[name]]
    if refused:
        raise ResumeRefused(f"{state_path} was trained with {', '.join(refused)}: resuming it with other values "
                            "would not continue that run; pass its values, or another --out for a new run")
    return [f"{name}: {old[name]!r} -> {new[name]!r}" for name in old if name not in quiet and differs[name]]


def check_replay_pair(state_path: Path, replay_path: Path, env_step: int) -> None:
    """Refuse (:class:`ResumeRefused`) a state at ``env_step`` without its replay file beside it, or
    beside one that cannot be read or was written at another env step (the run was stopped between
    the two renames of :func:`save_state`)."""
    if not replay_path.exists():
        raise ResumeRefused(f"{state_path} has no {replay_path} beside it: restore the pair, or start afresh")
    try:
        with np.load(replay_path) as data:
            replay_step = int(data["env_step"]) if "env_step" in data.files else env_step  # older runs lack the field
    except Exception as error:  # a torn copy fails in many ways: BadZipFile, EOFError, ...
        raise ResumeRefused(f"{replay_path} is not a replay buffer (numpy cannot read it: {one_line(error)}): "
                            "restore it from the run's last checkpoint, or start afresh") from error
    if replay_step != env_step:
        raise ResumeRefused(f"{replay_path} holds the replay of env step {replay_step} but {state_path} is at env "
                            f"step {env_step}: the run was stopped while checkpointing; restore a matching pair or "
                            "start afresh")


def save_state(out: Path, payload: dict[str, Any], replay: Any) -> None:
    """Write ``<out>/state.pt`` (weights_only-loadable) and ``<out>/replay.npz`` (``replay.state()``)
    atomically (temp file, rename).

    The replay file records the env step of its state, so a run killed between the two renames
    (new replay, old state) is refused on resume (:func:`check_replay_pair`) instead of continuing
    from a mismatched pair.
    """
    tmp = out / "state.pt.tmp"
    torch.save(payload, tmp)
    buf = out / "replay.npz.tmp"
    with open(buf, "wb") as fh:
        np.savez_compressed(fh, **replay.state(), env_step=np.int64(payload["env_step"]))
    os.replace(buf, out / "replay.npz")
    os.replace(tmp, out / "state.pt")


def restore(state: dict[str, Any], path: Path, rng: np.random.Generator, **loadables: Any) -> None:
    """Load ``state[name]`` into each of ``loadables`` (modules, optimisers; in order), then the
    Generator (``state["rng"]``) and torch's random state (``state["torch_rng"]``); :class:`ResumeRefused`
    naming ``path`` when they do not fit."""
    try:
        for name, loadable in loadables.items():
            loadable.load_state_dict(state[name])
        restore_rng(rng, state["rng"])
        torch.set_rng_state(state["torch_rng"])
    except (RuntimeError, ValueError, KeyError, TypeError) as error:
        raise ResumeRefused(f"{path} does not fit this run's networks or random state ({brief(error)}): restore it "
                            "from the run's last checkpoint, or start afresh") from error


def restore_replay(replay: Any, path: Path) -> None:
    """Load the replay file ``path`` into ``replay`` (its ``load_state``); :class:`ResumeRefused` naming
    the file when its arrays do not fit."""
    try:
        with np.load(path) as data:
            replay.load_state(data)
    except (ValueError, TypeError, KeyError) as error:
        raise ResumeRefused(f"{path} does not fit this run's replay buffer ({brief(error)}): restore it from the "
                            "run's last checkpoint, or start afresh") from error
