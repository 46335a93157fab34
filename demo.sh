#!/usr/bin/env bash
# Runs the whole system on this machine: the Open Arms robot on byte-exact emulated buses and a
# scripted operator station, talking Zenoh over loopback. Installs missing system packages first.
# Builds both binaries in release (asha-server and asha-operator, into target/release/), so the
# asha-operator line the demo prints works too; the first build takes about 15 minutes on 2 cores.
# Extra arguments go to `asha-server demo` (for example --duration-s 30 or --no-operator).
set -euo pipefail
cd "$(dirname "$0")"
. scripts/setup.sh
asha_setup
cargo build --release -p asha-server -p asha-operator
exec cargo run --release -q -p asha-server -- demo "$@"
