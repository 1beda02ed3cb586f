#!/usr/bin/env bash
# Installs what the browser tests need (make test-browser), where it is missing:
#   chromium (Debian's; the tests drive it headless: no browser is downloaded),
#   nodejs + npm (where there is no node), and playwright-core from the npm registry
#   (`npm ci` in tests/browser, from its package-lock.json).
# `make run` and `make test` do not need any of it. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(chromium)
command -v node >/dev/null 2>&1 || packages+=(nodejs)
command -v npm >/dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done

if [ "${#missing[@]}" -gt 0 ]; then
    echo "coincide browser setup: installing missing Debian packages: ${missing[*]}" >&2
    if [ "$(id -u)" -eq 0 ]; then
        sudo=()
    elif command -v sudo >/dev/null 2>&1; then
        sudo=(sudo)
    else
        echo "coincide browser setup: need root (or sudo) to install: ${missing[*]}" >&2
        echo "  run as root:  apt-get update && apt-get install -y ${missing[*]}" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    "${sudo[@]}" apt-get update -qq
    "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# playwright-core only (it never downloads a browser); the lock file pins it.
if [ ! -f tests/browser/node_modules/playwright-core/package.json ] ||
    [ tests/browser/package-lock.json -nt tests/browser/node_modules/.package-lock.json ]; then
    (cd tests/browser && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
fi
