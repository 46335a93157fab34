#!/usr/bin/env bash
# Installs the system packages the build needs when they are missing (Debian/Ubuntu).
# Sourced by ./test.sh and ./demo.sh; logic beyond package installation lives in Rust.
set -euo pipefail

asha_missing_packages() {
  local missing=()
  command -v cmake >/dev/null 2>&1 || missing+=(cmake)
  command -v nasm >/dev/null 2>&1 || missing+=(nasm)
  command -v pkg-config >/dev/null 2>&1 || missing+=(pkg-config)
  command -v cc >/dev/null 2>&1 || missing+=(build-essential)
  # asha-operator's gamepad support (gilrs) links libudev on Linux.
  pkg-config --exists libudev 2>/dev/null || missing+=(libudev-dev)
  # The dashboard's browser test (tests/it/dashboard.rs): headless Chromium driven from Node.
  if [ "${1:-}" = tests ]; then
    [ -x /usr/bin/chromium ] || missing+=(chromium)
    command -v chromedriver >/dev/null 2>&1 || missing+=(chromium-driver)
    command -v node >/dev/null 2>&1 || missing+=(nodejs)
    # The lip-sync test's real speech (server/src/media/lips/tests.rs).
    command -v espeak-ng >/dev/null 2>&1 || missing+=(espeak-ng)
  fi
  printf '%s\n' "${missing[@]}"
}

# `asha_setup tests` also installs what the tests need beyond the build (the browser test's,
# espeak-ng for the lip-sync test).
asha_setup() {
  if ! command -v cargo >/dev/null 2>&1; then
    echo "asha: cargo not found; install a Rust toolchain (https://rustup.rs) first" >&2
    exit 1
  fi
  local missing
  missing=$(asha_missing_packages "${1:-}" | tr '\n' ' ' | sed 's/ *$//')
  [ -z "$missing" ] && return 0
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "asha: installing system packages: $missing" >&2
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    # shellcheck disable=SC2086
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
  else
    echo "asha: missing system packages: $missing" >&2
    echo "asha: run: sudo apt-get install -y $missing" >&2
    exit 1
  fi
}
