#!/usr/bin/env bash
# Runs the whole system on this machine: the Open Arms robot on byte-exact emulated buses and a
# scripted operator station, talking Zenoh over loopback. Installs missing system packages first.
# Extra arguments go to `asha-server demo` (for example --duration-s 30 or --no-operator).
set -euo pipefail
cd "$(dirname "$0")"
. scripts/setup.sh
asha_setup
exec cargo run --release -p asha-server -- demo "$@"
