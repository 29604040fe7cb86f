"""The engine's views drawn in one compiled pass: a C function, built on first use, loaded with ctypes.

:meth:`envs.faces.engine.Engine.observe` over many robots costs about thirty numpy calls, each a pass
over memory: the gathers of the static views and the instructions, the sprite pre-test over every
pair of robots of a house, the occlusion cull and the drawing. :func:`observe` does all of it in one
loop over the robots, each robot's view drawn while it is still in cache, with the same tables and
the same arithmetic, so that it gives the same arrays bit for bit (``tests/test_kernels.py``).

The C source is below. It is compiled with the system's C compiler (``$CC``, else ``cc``) into a
shared library in the user's cache (``$FOLLOWNET_KERNEL_DIR``, else ``$XDG_CACHE_HOME`` or
``~/.cache``, then ``follownet-bench/``), named by a digest of the source and the compiler command,
built in a temporary file and renamed into place, so that concurrent first uses never see half a
library. :func:`library` returns None when there is no compiler or the build fails (the reason is in
:func:`unavailable_reason`); the engine then draws with numpy, which gives the same arrays.
``FOLLOWNET_COMPILED=0`` turns the compiled pass off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from envs.world.catalog import ROBOT

SOURCE = r"""
#include <stdint.h>
#include <string.h>

/* Views of robots rows[0..m): the static view vidx[i] and instruction row dir_row[i] (-1: zeros),
   then, for each robot with on[i], every other active robot of its house drawn in where its sprite
   is nearer than what is there (the engine's _composite: cull by the column maxima, then a per-pixel
   depth test; every sprite pixel is ROBOT, so the order of drawing does not matter). */
void follownet_observe(
    int64_t m, const int64_t *rows, const int64_t *vidx, const uint8_t *on, const int64_t *dir_row,
    int64_t hw, int64_t max_tokens,
    const uint8_t *semantic_table, const float *depth_table, const int64_t *tokens,
    uint8_t *out_semantic, float *out_depth, int64_t *out_instruction,
    int64_t robots, const int64_t *pose, const uint8_t *active,
    int64_t reach, int64_t span, int64_t key0, const int32_t *sprite_at,
    const float *colmax, int64_t colmax_stride, const int64_t *far_a, const int64_t *far_b,
    const float *near, const int64_t *sp_start, const int64_t *sp_len, const int64_t *sp_pix,
    const float *sp_dep, uint8_t robot_class)
{
    for (int64_t i = 0; i < m; i++) {
        int64_t v = vidx[i];
        uint8_t *sem = out_semantic + i * hw;
        float *dep = out_depth + i * hw;
        memcpy(sem, semantic_table + v * hw, (size_t)hw);
        memcpy(dep, depth_table + v * hw, (size_t)hw * sizeof(float));
        int64_t *ins = out_instruction + i * max_tokens;
        if (dir_row[i] >= 0)
            memcpy(ins, tokens + dir_row[i] * max_tokens, (size_t)max_tokens * sizeof(int64_t));
        else
            memset(ins, 0, (size_t)max_tokens * sizeof(int64_t));
        if (!on[i] || robots < 2 || sprite_at == 0)
            continue;
        int64_t b = rows[i];
        int64_t r = pose[3 * b], c = pose[3 * b + 1], h = pose[3 * b + 2];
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
"""

_P = ctypes.c_void_p
_I = ctypes.c_int64
#: The C function's argument types, in order.
_ARGTYPES = [_I, _P, _P, _P, _P, _I, _I, _P, _P, _P, _P, _P, _P, _I, _P, _P, _I, _I, _I, _P, _P, _I, _P, _P,
             _P, _P, _P, _P, _P, ctypes.c_uint8]

_library: Any = None
_reason = ""


def _compiler() -> list[str]:
    return shlex.split(os.environ.get("CC") or "cc")


def cache_directory() -> Path:
    """Where the compiled library is kept (see the module docstring)."""
    if os.environ.get("FOLLOWNET_KERNEL_DIR"):
        return Path(os.environ["FOLLOWNET_KERNEL_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "follownet-bench"


def library_path() -> Path:
    """The library's file, named by a digest of the source and the compiler command."""
    digest = hashlib.sha256((SOURCE + "\0" + " ".join(_compiler())).encode()).hexdigest()[:16]
    return cache_directory() / f"observe-{digest}.so"


def _build(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as work:
        source = Path(work) / "observe.c"
        source.write_text(SOURCE)
        built = Path(work) / "observe.so"
        command = [*_compiler(), "-O2", "-shared", "-fPIC", "-o", str(built), str(source)]
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed: {result.stderr.strip().splitlines()[-1:] or result.returncode}")
        os.replace(built, path)  # atomic: a concurrent user sees no library or a whole one


def library() -> Any:
    """The compiled function (built on first use, then cached for the process), or None."""
    global _library, _reason
    if _library is None:
        _library = False
        if os.environ.get("FOLLOWNET_COMPILED", "1") == "0":
            _reason = "FOLLOWNET_COMPILED=0"
        else:
            try:
                path = library_path()
                if not path.exists():
                    _build(path)
                function = ctypes.CDLL(str(path)).follownet_observe
                function.argtypes = _ARGTYPES
                function.restype = None
                _library = function
            except (OSError, RuntimeError, subprocess.SubprocessError) as error:
                _reason = f"{type(error).__name__}: {error}"
    return _library or None


def unavailable_reason() -> str:
    """Why :func:`library` is None ("" when it is not, or before the first call)."""
    return _reason


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


def observe(engine: Any, rows: np.ndarray, vidx: np.ndarray, on: np.ndarray, dir_row: np.ndarray,
            out: dict[str, np.ndarray]) -> bool:
    """Draw the views of ``rows`` into ``out`` (C-contiguous arrays of the engine's dtypes) with the
    compiled pass; False (nothing written) when it is unavailable or ``out`` does not fit it."""
    function = library()
    if function is None:
        return False
    semantic, depth, instruction = out["semantic"], out["depth"], out["instruction"]
    m = rows.size
    if not (semantic.flags.c_contiguous and depth.flags.c_contiguous and instruction.flags.c_contiguous
            and semantic.dtype == np.uint8 and depth.dtype == np.float32 and instruction.dtype == np.int64
            and len(semantic) == len(depth) == len(instruction) == m):
        return False
    e = engine
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    vidx = np.ascontiguousarray(vidx, dtype=np.int64)
    on = np.ascontiguousarray(on, dtype=np.uint8)
    dir_row = np.ascontiguousarray(dir_row, dtype=np.int64)
    sprites = e.sprites is not None and e.robots > 1
    pose = np.ascontiguousarray(e.pose, dtype=np.int64)
    active = e.active.view(np.uint8)
    null = None
    function(m, _ptr(rows), _ptr(vidx), _ptr(on), _ptr(dir_row), e.height * e.width, e.max_tokens,
             _ptr(e._semantic_table), _ptr(e._depth_table), _ptr(e._tokens),
             _ptr(semantic), _ptr(depth), _ptr(instruction),
             e.robots, _ptr(pose), _ptr(active),
             e.sprites.reach if sprites else 0, e._sprite_span if sprites else 0, e._sprite_key0 if sprites else 0,
             _ptr(e._sprite_at) if sprites else null,
             _ptr(e._colmax_flat) if sprites else null, e._colmax_stride if sprites else 0,
             _ptr(e._sp_far_a) if sprites else null, _ptr(e._sp_far_b) if sprites else null,
             _ptr(e._sp_near) if sprites else null, _ptr(e._sp_start) if sprites else null,
             _ptr(e._sp_len) if sprites else null, _ptr(e._sp_pix) if sprites else null,
             _ptr(e._sp_dep) if sprites else null, ROBOT)
    return True
