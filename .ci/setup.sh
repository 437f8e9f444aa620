#!/usr/bin/env bash
# Sets up everything the project needs on a fresh Debian machine: GL/EGL/Xvfb system packages (when
# missing and root), the Python 3.11 virtual environment and the project with its test extras.
# Idempotent: a stamp keyed on pyproject.toml skips the pip step when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
for pkg in libegl1 libgl1 libgl1-mesa-dri libgles2 xvfb xauth; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if ((${#need_apt[@]})); then
    if [ "$(id -u)" = 0 ]; then
        echo "setup: installing system packages: ${need_apt[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null
    else
        echo "setup: missing system packages (${need_apt[*]}); install them as root" >&2
    fi
fi

PY=${PYTHON:-python3.11}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv with $PY"
    "$PY" -m venv .venv
fi
stamp=.venv/.fabricdiffusion-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing Python packages (torch 2.13.0 CPU wheel, moderngl, OpenImageIO, ...)"
    .venv/bin/python -m pip install -q --upgrade pip
    # torch first and pinned, so nothing else can pull a CUDA build.
    .venv/bin/python -m pip install -q "torch==2.13.0"
    .venv/bin/python -m pip install -q -e ".[test]"
    echo "$want" > "$stamp"
fi

# The Khronos glTF-Validator for the export tests (npm package, pinned; into .tools/, not tracked).
GLTF_VALIDATOR=gltf-validator@2.0.0-dev.3.10
if command -v npm >/dev/null 2>&1; then
    if [ "$(cat .tools/.validator 2>/dev/null)" != "$GLTF_VALIDATOR" ]; then
        echo "setup: installing $GLTF_VALIDATOR"
        if npm install --silent --no-audit --no-fund --prefix .tools "$GLTF_VALIDATOR" >/dev/null; then
            echo "$GLTF_VALIDATOR" > .tools/.validator
        else
            echo "setup: could not install $GLTF_VALIDATOR (npm registry unreachable?)" >&2
        fi
    fi
else
    echo "setup: npm not found: the glTF-Validator tests will say the machine cannot run them" >&2
fi
