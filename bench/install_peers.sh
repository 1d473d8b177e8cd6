#!/usr/bin/env bash
# Install the benchmark peers of bench/peers.py (issue 5).
#   PyPI:   opencv-python-headless, scikit-image, moderngl (+ matplotlib for the growth plot)
#   Debian: libegl1 libegl-mesa0 libgl1-mesa-dri (Mesa llvmpipe behind headless EGL),
#           installed only when missing (needs root / apt).
# Usage: bash bench/install_peers.sh [--no-apt]
set -euo pipefail

PYTHON="${PYTHON:-python}"
"$PYTHON" -m pip install --quiet opencv-python-headless scikit-image moderngl matplotlib

if [[ "${1:-}" == "--no-apt" ]]; then
    exit 0
fi
missing=()
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done
if (( ${#missing[@]} )); then
    if ! command -v apt-get >/dev/null; then
        echo "install_peers: missing ${missing[*]} and no apt-get; the llvmpipe peer will be skipped" >&2
        exit 0
    fi
    SUDO=""
    if [[ "$(id -u)" != 0 ]]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
echo "install_peers: done"
