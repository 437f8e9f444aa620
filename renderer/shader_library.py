"""Loads the programs in shaders/: one .glsl per program with VERTEX_SHADER / FRAGMENT_SHADER blocks and
#include "name.glsl" lines resolved from shaders/ and shaders/lib/ (moderngl-window's layout; GLSL itself
has no include)."""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

SHADER_DIR = Path(__file__).resolve().parent.parent / "shaders"
GLSL_VERSION = "#version 330 core"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)


class ShaderSourceError(RuntimeError):
    pass


@lru_cache(maxsize=None)
def _read(name: str) -> str:
    for folder in (SHADER_DIR, SHADER_DIR / "lib"):
        path = folder / name
        if path.is_file():
            return path.read_text()
    raise ShaderSourceError(f"shader '{name}' not found in {SHADER_DIR} or its lib/")


def expand_includes(source: str, seen: tuple[str, ...] = ()) -> str:
    def replace(match: re.Match) -> str:
        name = match.group(1)
        if name in seen:
            return ""  # the include guards make a second copy empty anyway
        return expand_includes(_read(name), seen + (name,))
    return _INCLUDE.sub(replace, source)


def program_sources(name: str, defines: dict[str, str] | None = None) -> dict[str, str]:
    """Vertex and fragment source of shaders/<name>.glsl, ready for ctx.program(**sources)."""
    body = expand_includes(_read(name), (name,))
    extra = "".join(f"#define {k} {v}\n" for k, v in (defines or {}).items())
    return {
        "vertex_shader": f"{GLSL_VERSION}\n#define VERTEX_SHADER\n{extra}{body}",
        "fragment_shader": f"{GLSL_VERSION}\n#define FRAGMENT_SHADER\n{extra}{body}",
    }


def set_uniform(program, name: str, value) -> None:
    """Set a uniform if the program uses it (a shader variant compiles out what its features do not need)."""
    try:
        member = program[name]          # a dict lookup; `name in program` walks every member
    except KeyError:
        return
    if isinstance(value, bytes):
        member.write(value)
    else:
        member.value = value


def load_program(ctx, name: str, defines: dict[str, str] | None = None):
    try:
        return ctx.program(**program_sources(name, defines))
    except Exception as exc:  # moderngl raises a plain Error carrying the GLSL compiler log
        raise ShaderSourceError(f"shaders/{name}: {exc}") from exc
