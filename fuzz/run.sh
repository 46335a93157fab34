#!/usr/bin/env bash
# Builds the fuzz targets with the stable toolchain and runs libFuzzer on them.
#
#   fuzz/run.sh build                       build every target (dev profile; FUZZ_PROFILE=fuzz: all optimised)
#   fuzz/run.sh run TARGET [LIBFUZZER ARGS]  fuzz TARGET on its corpus (fuzz/corpus/TARGET),
#                                           new inputs go to fuzz/artifacts/work/TARGET
#   fuzz/run.sh smoke [SECONDS]             every target for SECONDS (default 5) on its corpus
#   fuzz/run.sh minimize TARGET             merge the work corpus into fuzz/corpus/TARGET
#   fuzz/run.sh list                        the targets
#
# Crashes are written to fuzz/artifacts/TARGET/ (crash-*, leak-*, timeout-*); reproduce one
# with `fuzz/run.sh run TARGET fuzz/artifacts/TARGET/crash-…`.
# CARGO_TARGET_DIR is honoured: with the workspace's target dir the build shares its
# dependencies (binaries land in $CARGO_TARGET_DIR/debug/, or $CARGO_TARGET_DIR/fuzz/ with
# FUZZ_PROFILE=fuzz).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if [ -n "${FUZZ_PROTOCOL_ONLY:-}" ]; then
    # FUZZ_PROTOCOL_ONLY=1: only the protocol targets (a build of seconds, no Zenoh).
    targets=(protocol_messages media)
else
    targets=(feetech_receiver feetech_driver maestro protocol_messages media bridge_json hardware_config robot_config collision_config operator_config)
fi
target_dir="${CARGO_TARGET_DIR:-$here/target}"
# dev (default): shares the dependencies of the workspace's debug build; fuzz: all optimised.
profile="${FUZZ_PROFILE:-dev}"
case "$profile" in
    dev) bin_dir="$target_dir/debug" ;;
    *) bin_dir="$target_dir/$profile" ;;
esac

build() {
    # The server and station targets need the crate's `server` feature; the protocol ones not.
    local features=(--features server)
    if [ -n "${FUZZ_PROTOCOL_ONLY:-}" ]; then
        features=()
    fi
    (cd "$here" && RUSTC_WRAPPER="$here/instrument.sh" \
        cargo build --profile "$profile" --locked --bins "${features[@]}")
}

# The input size limit of a target. The config loaders' seeds are the shipped files (up to
# 15 KB): a shorter limit would cut them, and a cut TOML file never gets past the parser.
max_len() {
    case "$1" in
        hardware_config | robot_config | collision_config | operator_config) echo 32768 ;;
        *) echo 4096 ;;
    esac
}

# One target on its committed corpus (read-only) plus a work corpus for what it finds.
run() {
    local target="$1"
    shift
    mkdir -p "$here/artifacts/$target" "$here/artifacts/work/$target" "$here/corpus/$target"
    "$bin_dir/$target" -artifact_prefix="$here/artifacts/$target/" -max_len="$(max_len "$target")" \
        -print_final_stats=1 "$@" "$here/artifacts/work/$target" "$here/corpus/$target"
}

case "${1:-}" in
    build) build ;;
    run)
        shift
        run "$@"
        ;;
    smoke)
        seconds="${2:-5}"
        build
        for target in "${targets[@]}"; do
            echo "fuzz smoke: $target for ${seconds}s"
            log="$here/artifacts/smoke-$target.log"
            mkdir -p "$here/artifacts"
            status=0
            run "$target" -max_total_time="$seconds" >"$log" 2>&1 || status=$?
            grep -E "stat::number_of_executed_units|ERROR|panicked|SUMMARY" "$log" || true
            if [ "$status" -ne 0 ]; then
                tail -n 40 "$log" >&2
                echo "fuzz smoke: $target FAILED (see fuzz/artifacts/$target/)" >&2
                exit 1
            fi
        done
        ;;
    minimize)
        target="$2"
        mkdir -p "$here/corpus/$target.min"
        "$bin_dir/$target" -merge=1 -max_len="$(max_len "$target")" "$here/corpus/$target.min" \
            "$here/corpus/$target" "$here/artifacts/work/$target"
        rm -rf "$here/corpus/$target"
        mv "$here/corpus/$target.min" "$here/corpus/$target"
        ;;
    list) printf '%s\n' "${targets[@]}" ;;
    *)
        sed -n '2,14p' "$0"
        exit 2
        ;;
esac
