#!/usr/bin/env bash
# Installs the Debian packages coincide needs, where they are missing:
#   pkg-config, libhdf5-dev (recordings), libudev-dev (serial ports),
#   mesa-vulkan-drivers + libvulkan1 (lavapipe: the wgpu renderer on a CPU),
#   python3-h5py (the recordings' interop tests read and write them with Debian's
#   /usr/bin/python3 and h5py).
# Safe to run again: it installs nothing when everything is there.
set -euo pipefail

packages=(pkg-config libhdf5-dev libudev-dev mesa-vulkan-drivers libvulkan1 python3-h5py)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done

if [ "${#missing[@]}" -eq 0 ]; then
    exit 0
fi

echo "coincide setup: installing missing Debian packages: ${missing[*]}" >&2
if [ "$(id -u)" -eq 0 ]; then
    sudo=()
elif command -v sudo >/dev/null 2>&1; then
    sudo=(sudo)
else
    echo "coincide setup: need root (or sudo) to install: ${missing[*]}" >&2
    echo "  run as root:  apt-get update && apt-get install -y ${missing[*]}" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo[@]}" apt-get update -qq
"${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "coincide setup: done" >&2
