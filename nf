#!/usr/bin/env bash
# One entry point for a fresh machine: make sure the locked environment exists, then run the command in it.
#   ./nf neuroflyer fly --backend pd --task undock     # the main job
#   ./nf pytest                                        # the tests
# Set-up happens only when the lock or pyproject changed since the last sync, so repeat calls are instant.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

UV_VERSION="0.13.14"
python310() {
  # lava-nc 0.10.0 and lava-dl 0.6.0 import only on Python 3.10.
  if command -v pyenv >/dev/null 2>&1; then
    local prefix
    prefix="$(pyenv prefix 3.10.13 2>/dev/null || pyenv prefix 3.10 2>/dev/null || true)"
    if [ -n "$prefix" ] && [ -x "$prefix/bin/python" ]; then echo "$prefix/bin/python"; return; fi
  fi
  for cand in python3.10 "$HOME/.pyenv/versions/3.10.13/bin/python"; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null; then
      command -v "$cand"; return
    fi
  done
  echo "nf: Python 3.10 is required (lava-nc 0.10.0 does not import on 3.11); install it, e.g. 'pyenv install 3.10.13'" >&2
  exit 1
}

stamp=".venv/.nf-synced"
if [ ! -x .venv/bin/python ] || [ ! -f "$stamp" ] || [ uv.lock -nt "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  py="$(python310)"
  if [ ! -x .tools/bin/uv ] || [ "$(.tools/bin/uv --version | cut -d' ' -f2)" != "$UV_VERSION" ]; then
    echo "nf: installing uv $UV_VERSION into .tools/" >&2
    rm -rf .tools
    "$py" -m venv .tools
    .tools/bin/python -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION"
  fi
  echo "nf: syncing .venv from uv.lock (the first time downloads torch, a few GB)" >&2
  # An explicit interpreter stops uv from trying to download one, which fails on this network.
  UV_PYTHON_DOWNLOADS=never .tools/bin/uv sync --frozen --python "$py"
  touch "$stamp"
fi

# lava-loihi and nxcore come from Intel (INRC members), not from the lock, and `uv sync` removes what the lock
# does not name. NF_LOIHI_WHEELS names the folder holding Intel's wheels; they are installed without their
# dependencies after every sync (the lock's lava-nc stays), so they survive ./nf calls. docs/loihi2_first_run.md.
if [ -n "${NF_LOIHI_WHEELS:-}" ]; then
  loihi_stamp=".venv/.nf-loihi"
  shopt -s nullglob
  wheels=("$NF_LOIHI_WHEELS"/*.whl)
  shopt -u nullglob
  if [ ${#wheels[@]} -eq 0 ]; then
    echo "nf: NF_LOIHI_WHEELS=$NF_LOIHI_WHEELS holds no .whl files (Intel's lava-loihi and nxcore wheels)" >&2
    exit 2
  fi
  stale=0
  [ -f "$loihi_stamp" ] && [ ! "$stamp" -nt "$loihi_stamp" ] || stale=1
  for w in "${wheels[@]}"; do [ "$w" -nt "$loihi_stamp" ] && stale=1; done
  if [ "$stale" -eq 1 ]; then
    echo "nf: installing ${#wheels[@]} wheel(s) from NF_LOIHI_WHEELS without their dependencies" >&2
    .tools/bin/uv pip install --python .venv/bin/python --no-deps --no-index "${wheels[@]}"
    touch "$loihi_stamp"
  fi
fi

if [ $# -eq 0 ]; then
  echo "usage: ./nf COMMAND [ARGS...]   e.g. ./nf neuroflyer --help, ./nf pytest" >&2
  exit 2
fi
export PATH="$here/.venv/bin:$PATH"
exec "$@"
