#!/usr/bin/env bash
# Build the DexGrasp workspace from nothing: Debian packages, the project venv (.venv, Python 3.11)
# with every version from requirements.txt, the include-path fix of the ROS 2 wheels, colcon build.
# Idempotent: each step is skipped when its stamp says it is done, so a second run takes seconds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
python="${DEXGRASP_PYTHON:-python3.11}"
log() { printf '[bootstrap] %s\n' "$*"; }

# 1. Debian packages: open3d needs libusb-1.0.
if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then
  log "installing libusb-1.0-0 (needed by open3d)"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

# 2. The venv with every pinned version.
if [ ! -x "$venv/bin/python" ]; then
  log "creating $venv with $python"
  "$python" -m venv "$venv"
fi
req_hash="$(sha256sum requirements.txt | cut -c1-16)"
if [ "$(cat "$venv/.requirements-stamp" 2>/dev/null)" != "$req_hash" ]; then
  log "installing requirements.txt into the venv (a few minutes on a fresh machine)"
  # This machine's pip config names local wheel folders that may not exist; drop those warnings.
  "$venv/bin/pip" install -q --disable-pip-version-check -r requirements.txt \
    2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
  echo "$req_hash" > "$venv/.requirements-stamp"
fi

# 3. The ROS 2 wheels export CMake files that name the include dirs of the machine that built them
#    (/opt/python/cp311-cp311/...); point them at this Python's and numpy's.
py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
mapfile -t exports < <(grep -rl '/opt/python/cp311-cp311' "$venv/share" --include='*Export.cmake' 2>/dev/null || true)
if [ "${#exports[@]}" -gt 0 ]; then
  log "rewriting include paths in ${#exports[@]} exported CMake files"
  sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${np_include}#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#${py_include}#g" \
    "${exports[@]}"
fi

# 4. colcon build, skipped when no file under src/ or colcon.meta changed since the last build.
# shellcheck source=/dev/null
source "$root/scripts/env.sh" --no-install
src_hash="$(find src colcon.meta -type f -not -path '*/__pycache__/*' -print0 | sort -z \
  | xargs -0 sha256sum | sha256sum | cut -c1-16)"
if [ "$(cat build/.src-stamp 2>/dev/null)" != "$src_hash" ] || [ ! -f install/setup.sh ]; then
  log "colcon build"
  # CMake's FindPython3 prefers $VIRTUAL_ENV (set by env.sh), so rosidl generates for the venv Python.
  colcon --log-base log build --metas colcon.meta --event-handlers console_cohesion- summary+
  echo "$src_hash" > build/.src-stamp
fi
log "done: source scripts/env.sh to use the workspace"
