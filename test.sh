#!/usr/bin/env bash
# Runs the whole test suite: installs missing system packages, builds the binaries the
# end-to-end tests spawn, then runs every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")"
. scripts/setup.sh
asha_setup tests
cargo build --workspace --bins
cargo test --workspace "$@"
