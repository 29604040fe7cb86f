"""The engine's compiled kernel: the rules and the views in C, built on first use, loaded with ctypes.

The vectorised kernel of :mod:`envs.faces.engine` pays a pass over memory for each of its numpy
calls: about twenty for a step of the rules, thirty for the views (the gathers of the static views
and the instructions, the sprite pre-test over every pair of robots of a house, the occlusion cull
and the drawing). Here :func:`step` runs the scalar kernel's loops in C, house by house (a robot
only meets its house-mates), and :func:`observe` draws each robot's view in one loop, while it is
still in cache, with the same tables and the same arithmetic, so that both give the same arrays bit
for bit as the other kernels (``tests/test_kernels.py``; the fuzz test checks the rules on each).

The C source is below. It is compiled with the system's C compiler (``$CC``, else ``cc``) into a
shared library in the user's cache (``$FOLLOWNET_KERNEL_DIR``, else ``$XDG_CACHE_HOME`` or
``~/.cache``, then ``follownet-bench/``), named by a digest of the source, the compiler command and
the platform, built in a temporary file and renamed into place, so that concurrent first uses never
see half a library (one that will not load is built again). :func:`library` returns None when there
is no compiler or the build fails (the reason is in :func:`unavailable_reason`); the engine then
uses its vectorised kernel, which gives the same arrays. ``FOLLOWNET_COMPILED=0`` turns the
compiled kernel off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from envs.world.catalog import ROBOT

SOURCE = r"""
#include <stdint.h>
#include <string.h>

/* Views of robots rows[0..m): which of them are seen (include_inactive: every robot that has
   played an episode; else the active ones), the static view of each seen robot's pose (the blank
   view otherwise) and its direction's tokens (zeros otherwise), then, for each seen robot, every
   other active robot of its house drawn in where its sprite is nearer than what is there (the
   engine's _composite: cull by the column maxima, then a per-pixel depth test; every sprite pixel
   is ROBOT, so the order of drawing does not matter). */
void follownet_observe(
    int64_t m, const int64_t *rows, int64_t include_inactive, int64_t hw, int64_t max_tokens,
    const uint8_t *semantic_table, const float *depth_table, const int64_t *tokens,
    uint8_t *out_semantic, float *out_depth, int64_t *out_instruction,
    int64_t robots, const int64_t *pose, const uint8_t *active, const int64_t *direction,
    const int64_t *view_of_pose, const int64_t *pose_offset, const int64_t *slot_house, const int64_t *cols,
    int64_t blank_view, int64_t draw,
    int64_t reach, int64_t span, int64_t key0, const int32_t *sprite_at,
    const float *colmax, int64_t colmax_stride, const int64_t *far_a, const int64_t *far_b,
    const float *near, const int64_t *sp_start, const int64_t *sp_len, const int64_t *sp_pix,
    const float *sp_dep, uint8_t robot_class)
{
    for (int64_t i = 0; i < m; i++) {
        int64_t b = rows[i], d = direction[b];
        int seen = include_inactive ? d >= 0 : active[b] != 0;
        int64_t r = pose[3 * b], c = pose[3 * b + 1], h = pose[3 * b + 2];
        int64_t v = blank_view;
        if (seen) {
            int64_t house = slot_house[b / robots];
            v = view_of_pose[pose_offset[house] + (r * cols[house] + c) * 4 + h];
        }
        uint8_t *sem = out_semantic + i * hw;
        float *dep = out_depth + i * hw;
        memcpy(sem, semantic_table + v * hw, (size_t)hw);
        memcpy(dep, depth_table + v * hw, (size_t)hw * sizeof(float));
        int64_t *ins = out_instruction + i * max_tokens;
        if (seen && d >= 0)
            memcpy(ins, tokens + d * max_tokens, (size_t)max_tokens * sizeof(int64_t));
        else
            memset(ins, 0, (size_t)max_tokens * sizeof(int64_t));
        if (!seen || !draw)
            continue;
        int64_t first = (b / robots) * robots;
        const float *cm = colmax + v * colmax_stride;
        for (int64_t o = first; o < first + robots; o++) {
            if (o == b || !active[o])
                continue;
            int64_t d_r = pose[3 * o] - r, d_c = pose[3 * o + 1] - c;
            if (d_r < -reach || d_r > reach || d_c < -reach || d_c > reach)
                continue;
            int32_t s = sprite_at[(h * span + d_r) * span + d_c + key0];
            if (s < 0)
                continue;
            float fa = cm[far_a[s]], fb = cm[far_b[s]];
            float far = fa > fb ? fa : fb;
            if (!(far > near[s]))
                continue;
            const int64_t *pix = sp_pix + sp_start[s];
            const float *d = sp_dep + sp_start[s];
            for (int64_t k = 0; k < sp_len[s]; k++) {
                int64_t t = pix[k];
                if (d[k] < dep[t]) {
                    dep[t] = d[k];
                    sem[t] = robot_class;
                }
            }
        }
    }
}

/* One step of the rules (envs/faces/engine.py's module docstring, rules 1 to 4) for every house
   slot: the scalar kernel's loops, house by house (a robot only meets the robots of its own house).
   scratch holds 6 * robots int64. */
void follownet_step(
    int64_t slots, int64_t robots, const int64_t *act, uint8_t *active, int64_t *pose,
    int64_t *steps, int16_t *path, int64_t path_stride, const int64_t *slot_house, const int64_t *cols,
    const int64_t *pose_offset, int64_t max_cells, const uint8_t *blocked, int64_t *occ,
    const int64_t *direction, int64_t *next_wp, const int64_t *num_wp, const int64_t *wp_offset,
    int64_t wmax, const uint8_t *wp_flat, int64_t *reached, double *ret, int64_t *bumps,
    uint8_t *terminated, uint8_t *truncated, int64_t step_limit, const int64_t *dr, const int64_t *dc,
    double *reward, uint8_t *term, uint8_t *trunc, int64_t *scratch, int64_t forward,
    double final_reward, double intermediate_reward)
{
    int64_t *mover = scratch, *target = scratch + robots, *source = scratch + 2 * robots;
    int64_t *holder = scratch + 3 * robots, *ok = scratch + 4 * robots, *sole = scratch + 5 * robots;
    for (int64_t k = 0; k < slots; k++) {
        int64_t b0 = k * robots, house = slot_house[k], C = cols[house], cbase = k * max_cells;
        int64_t movers = 0, live = 0;
        for (int64_t b = b0; b < b0 + robots; b++) {  /* rule 1: turns; rule 2a: walls */
            if (!active[b])
                continue;
            live++;
            int64_t *p = pose + 3 * b;
            if (act[b] != forward) {
                p[2] = (p[2] + (act[b] - 1)) & 3;
                continue;
            }
            if (blocked[pose_offset[house] + (p[0] * C + p[1]) * 4 + p[2]]) {
                bumps[b] += 1;
                continue;
            }
            mover[movers] = b;
            target[movers] = cbase + (p[0] + dr[p[2]]) * C + p[1] + dc[p[2]];
            source[movers] = cbase + p[0] * C + p[1];
            movers++;
        }
        if (live == 0)
            continue;
        /* rule 2b: a node claimed twice goes to nobody; 2c: into a held node iff its holder leaves
           (the least fixed point) */
        for (int64_t i = 0; i < movers; i++) {
            int64_t claims = 0;
            for (int64_t j = 0; j < movers; j++)
                claims += target[j] == target[i];
            sole[i] = claims == 1;
            holder[i] = occ[target[i]];
            ok[i] = sole[i] && holder[i] < 0;
        }
        for (int changed = 1; changed;) {
            changed = 0;
            for (int64_t i = 0; i < movers; i++) {
                if (ok[i] || !sole[i] || holder[i] < 0)
                    continue;
                for (int64_t j = 0; j < movers; j++) {
                    if (mover[j] == holder[i] && ok[j]) {
                        ok[i] = 1;
                        changed = 1;
                        break;
                    }
                }
            }
        }
        for (int64_t i = 0; i < movers; i++) {
            if (ok[i])
                occ[source[i]] = -1;
            else
                bumps[mover[i]] += 1;
        }
        for (int64_t i = 0; i < movers; i++) {
            if (!ok[i])
                continue;
            int64_t *p = pose + 3 * mover[i];
            p[0] += dr[p[2]];
            p[1] += dc[p[2]];
            occ[target[i]] = mover[i];
        }
        for (int64_t b = b0; b < b0 + robots; b++) {  /* rules 3 and 4: waypoints, rewards, the end */
            if (!active[b])
                continue;
            int64_t *p = pose + 3 * b;
            int64_t t = ++steps[b];
            int16_t *at = path + b * path_stride + 3 * t;
            at[0] = (int16_t)p[0];
            at[1] = (int16_t)p[1];
            at[2] = (int16_t)p[2];
            int64_t cell = p[0] * C + p[1], d = direction[b], nw = num_wp[d], j = next_wp[b];
            double paid = 0.0;
            while (j < nw && wp_flat[wp_offset[d * wmax + j] + cell]) {
                paid += j + 1 >= nw ? final_reward : intermediate_reward;
                reached[b * wmax + j] = t;
                j++;
            }
            next_wp[b] = j;
            reward[b] = paid;
            ret[b] += paid;
            if (j >= nw) {
                term[b] = terminated[b] = 1;
            } else if (t >= step_limit) {
                trunc[b] = truncated[b] = 1;
            } else {
                continue;
            }
            occ[cbase + cell] = -1;
            active[b] = 0;
        }
    }
}
"""

_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double
#: The C functions' argument types, in order.
_ARGTYPES = {
    "follownet_observe": [_I, _P, _I, _I, _I, _P, _P, _P, _P, _P, _P, _I, _P, _P, _P, _P, _P, _P, _P, _I, _I,
                          _I, _I, _I, _P, _P, _I, _P, _P, _P, _P, _P, _P, _P, ctypes.c_uint8],
    "follownet_step": [_I, _I, _P, _P, _P, _P, _P, _I, _P, _P, _P, _I, _P, _P, _P, _P, _P, _P, _I, _P, _P, _P, _P,
                       _P, _P, _I, _P, _P, _P, _P, _P, _P, _I, _D, _D],
}
#: The engine's arrays the C code reads or writes in place, with the dtypes it expects (the sprite
#: tables exist only in an engine that draws robots).
ARRAYS = {
    "active": np.bool_, "pose": np.int64, "steps": np.int64, "path": np.int16, "slot_house": np.int64,
    "_cols": np.int64, "_pose_offset": np.int64, "_blocked": np.bool_, "_occ": np.int64, "direction": np.int64,
    "next_waypoint": np.int64, "num_waypoints": np.int64, "_wp_offset": np.int64, "_wp_flat": np.bool_,
    "reached": np.int64, "ret": np.float64, "bumps": np.int64, "terminated": np.bool_, "truncated": np.bool_,
    "_compiled_scratch": np.int64, "_semantic_table": np.uint8, "_depth_table": np.float32, "_tokens": np.int64,
    "_view_of_pose": np.int64,
}
SPRITE_ARRAYS = {
    "_sprite_at": np.int32, "_colmax_flat": np.float32, "_sp_far_a": np.int64, "_sp_far_b": np.int64,
    "_sp_near": np.float32, "_sp_start": np.int64, "_sp_len": np.int64, "_sp_pix": np.int64, "_sp_dep": np.float32,
}

#: How the library is compiled (no contraction of a * b + c into one rounding: the floating point of
#: the other kernels).
CFLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")

_library: Any = None
_reason = ""
_lock = threading.Lock()


def _compiler() -> list[str]:
    return shlex.split(os.environ.get("CC") or "cc")


def cache_directory() -> Path:
    """Where the compiled library is kept (see the module docstring)."""
    if os.environ.get("FOLLOWNET_KERNEL_DIR"):
        return Path(os.environ["FOLLOWNET_KERNEL_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "follownet-bench"


def _compiler_version() -> str:
    try:
        result = subprocess.run([*_compiler(), "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""  # no compiler: the build says so
    return (result.stdout.splitlines() or [""])[0]


def library_path() -> Path:
    """The library's file, named by a digest of the source, the compiler (command, flags, version) and
    the platform."""
    key = "\0".join([SOURCE, " ".join(_compiler()), " ".join(CFLAGS), _compiler_version(), sys.platform,
                      platform.machine()])
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return cache_directory() / f"kernel-{digest}.so"


def _build(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as work:
        source = Path(work) / "kernel.c"
        source.write_text(SOURCE)
        built = Path(work) / "kernel.so"
        command = [*_compiler(), *CFLAGS, "-o", str(built), str(source)]
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
        if result.returncode != 0:
            last = (result.stderr.strip().splitlines() or [f"exit status {result.returncode}"])[-1]
            raise RuntimeError(f"{' '.join(command)} failed: {last}")
        os.replace(built, path)  # atomic: a concurrent user sees no library or a whole one


def library() -> Any:
    """The compiled library (built on first use, then cached for the process), or None."""
    global _library, _reason
    if _library is None:
        with _lock:  # one thread builds; the others wait for its answer
            if _library is None:
                _library, _reason = _load()
    return _library or None


def _load() -> tuple[Any, str]:
    """(the library, "") or (False, why not)."""
    if os.environ.get("FOLLOWNET_COMPILED", "1") == "0":
        return False, "FOLLOWNET_COMPILED=0"
    try:
        path = library_path()
        if not path.exists():
            _build(path)
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:  # not loadable here (a damaged file, another machine's build): build it again
            _build(path)
            lib = ctypes.CDLL(str(path))
        for name, argtypes in _ARGTYPES.items():
            function = getattr(lib, name)
            function.argtypes, function.restype = argtypes, None
        return lib, ""
    except (OSError, RuntimeError, AttributeError, subprocess.SubprocessError) as error:
        return False, f"{type(error).__name__}: {error}"


def unavailable_reason() -> str:
    """Why :func:`library` is None ("" when it is not, or before the first call)."""
    return _reason


class _Pointers:
    """The addresses of an engine's arrays, checked once against :data:`ARRAYS` (a ``TypeError`` names
    the first that is not as the C code expects); valid while the engine holds the same arrays."""

    def __init__(self, engine: Any) -> None:
        self.sprites = engine.sprites
        self.draws = engine.sprites is not None and engine.robots > 1
        wanted = {**ARRAYS, **(SPRITE_ARRAYS if self.draws else {})}
        self.arrays = {name: getattr(engine, name) for name in wanted}
        for name, array in self.arrays.items():
            if array.dtype != wanted[name] or not array.flags.c_contiguous:
                raise TypeError(f"engine.{name} is a {'' if array.flags.c_contiguous else 'non-'}contiguous "
                                f"{array.dtype} array: the compiled kernel needs a contiguous {np.dtype(wanted[name])} one")
        self.at = {name: array.ctypes.data for name, array in self.arrays.items()}

    def current(self, engine: Any) -> bool:
        return engine.sprites is self.sprites and all(getattr(engine, name) is array
                                                      for name, array in self.arrays.items())

    def __reduce__(self) -> tuple:
        # a copied or unpickled engine holds other arrays at other addresses: it looks its own up
        return (_none, ())


def _none() -> None:
    return None


def _pointers(engine: Any) -> _Pointers:
    cached = getattr(engine, "_compiled_pointers", None)
    if cached is None or not cached.current(engine):
        cached = engine._compiled_pointers = _Pointers(engine)
    return cached


def _fits(array: np.ndarray, dtype: Any, shape: tuple[int, ...]) -> bool:
    return (isinstance(array, np.ndarray) and array.flags.c_contiguous and array.flags.writeable
            and array.dtype == dtype and array.shape == shape)


def observe(engine: Any, rows: np.ndarray, include_inactive: bool, out: dict[str, np.ndarray]) -> bool:
    """Draw the views of robots ``rows`` (valid indices, int64) into ``out`` with the compiled loop, as
    :meth:`envs.faces.engine.Engine.observe` does; False (nothing written) when the kernel is
    unavailable or ``out`` is not writable C-contiguous arrays of the engine's dtypes and the
    observation's shapes (the numpy path then writes them, or says what is wrong)."""
    lib = library()
    e = engine
    semantic, depth, instruction = out["semantic"], out["depth"], out["instruction"]
    m = rows.size
    if lib is None or not (_fits(semantic, np.uint8, (m, e.height, e.width))
                           and _fits(depth, np.float32, (m, e.height, e.width))
                           and _fits(instruction, np.int64, (m, e.max_tokens))):
        return False
    pointers = _pointers(e)
    at, draw = pointers.at, pointers.draws
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    sprite = (lambda name: at[name]) if draw else (lambda name: None)
    lib.follownet_observe(
        m, rows.ctypes.data, int(include_inactive), e.height * e.width, e.max_tokens,
        at["_semantic_table"], at["_depth_table"], at["_tokens"],
        semantic.ctypes.data, depth.ctypes.data, instruction.ctypes.data,
        e.robots, at["pose"], at["active"], at["direction"], at["_view_of_pose"], at["_pose_offset"],
        at["slot_house"], at["_cols"], e.blank_view, int(draw),
        e.sprites.reach if draw else 0, e._sprite_span if draw else 0, e._sprite_key0 if draw else 0,
        sprite("_sprite_at"), sprite("_colmax_flat"), e._colmax_stride if draw else 0, sprite("_sp_far_a"),
        sprite("_sp_far_b"), sprite("_sp_near"), sprite("_sp_start"), sprite("_sp_len"), sprite("_sp_pix"),
        sprite("_sp_dep"), ROBOT)
    return True


def step(engine: Any, act: np.ndarray, forward: int, final_reward: float, intermediate_reward: float,
         dr: np.ndarray, dc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`envs.faces.engine.Engine.step` (the rules) with the compiled loops, given the engine's
    constants (the forward action, the rewards, the row and column step of each heading as int64
    arrays): the same states and returns as the other kernels; None (nothing done) when the kernel
    is unavailable. ``ValueError`` for actions that are not one per robot, or a ``step_limit`` raised
    past the engine's path table."""
    lib = library()
    if lib is None:
        return None
    e = engine
    B = e.num_robots
    if np.shape(act) != (B,):
        raise ValueError(f"actions must be one per robot, shape ({B},), got shape {np.shape(act)}")
    if not 0 < e.step_limit < e.path.shape[1]:
        raise ValueError(f"engine.step_limit {e.step_limit} is past its path table ({e.path.shape[1] - 1} steps): "
                         "give the step limit when the engine is built")
    at = _pointers(e).at
    act = np.ascontiguousarray(act, dtype=np.int64)
    reward = np.zeros(B, dtype=np.float64)
    term = np.zeros(B, dtype=bool)
    trunc = np.zeros(B, dtype=bool)
    lib.follownet_step(
        e.slots, e.robots, act.ctypes.data, at["active"], at["pose"], at["steps"], at["path"], e.path.shape[1] * 3,
        at["slot_house"], at["_cols"], at["_pose_offset"], e._max_cells, at["_blocked"], at["_occ"],
        at["direction"], at["next_waypoint"], at["num_waypoints"], at["_wp_offset"], e._wp_offset.shape[1],
        at["_wp_flat"], at["reached"], at["ret"], at["bumps"], at["terminated"], at["truncated"], e.step_limit,
        dr.ctypes.data, dc.ctypes.data, reward.ctypes.data, term.ctypes.data, trunc.ctypes.data,
        at["_compiled_scratch"], forward, final_reward, intermediate_reward)
    return reward, term, trunc
