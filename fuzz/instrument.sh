#!/usr/bin/env bash
# RUSTC_WRAPPER for fuzz builds: adds libFuzzer's coverage instrumentation (SanitizerCoverage,
# stable `-C` flags only) to the crates under test and the fuzz targets, and builds every other
# dependency as usual (faster builds, and coverage stays on our code and its generic serde code).
rustc="$1"
shift
crate=""
prev=""
for arg in "$@"; do
    if [ "$prev" = "--crate-name" ]; then crate="$arg"; fi
    prev="$arg"
done
case "$crate" in
    asha_protocol | asha_server | asha_operator | feetech_* | maestro | protocol_messages | media | bridge_json | hardware_config | robot_config | operator_config)
        exec "$rustc" "$@" \
            -Cpasses=sancov-module \
            -Cllvm-args=-sanitizer-coverage-level=4 \
            -Cllvm-args=-sanitizer-coverage-inline-8bit-counters \
            -Cllvm-args=-sanitizer-coverage-pc-table \
            -Cllvm-args=-sanitizer-coverage-trace-compares \
            --cfg fuzzing
        ;;
    *) exec "$rustc" "$@" ;;
esac
