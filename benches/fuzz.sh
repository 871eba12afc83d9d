#!/usr/bin/env bash
# Coverage-guided fuzzing (cargo-fuzz / libFuzzer, nightly) of every parser that
# reads outside data; see fuzz/fuzz_targets/. Each target runs SECONDS (default
# 600) from seeds taken in place from the repository and $PYLONLOC_DATA, under
# AddressSanitizer, with limits on memory (an input may not make the parser
# allocate without bound) and on time per input (no hangs).
#
#   benches/fuzz.sh [--seconds N] [TARGET...]
#
# Report: target/fuzz-report/report.md (executions, coverage, crashes per target).
# A crash leaves its input in fuzz/artifacts/TARGET/ and fails the script; turn it
# into a regression test with the input embedded.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=600
targets=()
while [ $# -gt 0 ]; do
    case "$1" in
        --seconds) seconds="$2"; shift 2 ;;
        *) targets+=("$1"); shift ;;
    esac
done
data="${PYLONLOC_DATA:-../shared/data}"
if [ ${#targets[@]} -eq 0 ]; then
    targets=(pcd ply las xyz_text scenario launch_file ouster_packets ouster_metadata pcap mavlink ros_log pointcloud2 remote_wire)
fi
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
cargo +nightly fuzz build -O

out=target/fuzz-report
mkdir -p "$out"
seed() { # target files...: seeds the corpus (outside the repository)
    local t=$1; shift
    mkdir -p "target/fuzz-corpus/$t"
    for f in "$@"; do
        [ -f "$f" ] && head -c 65536 "$f" > "target/fuzz-corpus/$t/seed-$(basename "$f")"
    done
    return 0
}
seed pcd "$data"/pcl/test/bun0.pcd "$data"/pcl/test/car6.pcd "$data"/ctu_octomap/data/*.pcd models/*.pcd
seed ply "$data"/small_gicp/data/*.ply
seed scenario scenarios/*.toml
seed launch_file launch.toml launch.uav.toml
seed ouster_metadata "$data"/ouster/*.json
seed pcap "$data"/ouster/*.pcap
printf '1.0 2.0 3.0\n4 5 6 7 8\n' > target/fuzz-corpus/seed.xyz
seed xyz_text target/fuzz-corpus/seed.xyz
# Logs written by rosbags (the tests' independent writer), when this Python has it.
python="${PYLONLOC_PYTHON:-python3}"
if "$python" -c "import rosbags, numpy" 2>/dev/null; then
    logs=target/fuzz-corpus/logs
    rm -rf "$logs" && mkdir -p "$logs"
    for kind in ros1 ros1-bz2 ros1-lz4 mcap; do
        "$python" tests/fixtures/write_log.py "$logs/$kind" "$kind" 2
    done
    seed ros_log "$logs"/ros1 "$logs"/ros1-bz2 "$logs"/ros1-lz4 "$logs"/mcap/*.mcap
else
    echo "no rosbags in $python: ros_log starts without seeds" >&2
fi
# LAS 1.2 and 1.4 models written by laspy, when this Python has it.
if "$python" -c "import laspy, numpy" 2>/dev/null; then
    for v in "1.2 3" "1.4 6"; do
        set -- $v
        "$python" tests/fixtures/write_las.py "target/fuzz-corpus/seed-$2.las" /dev/null "$1" "$2"
    done
    seed las target/fuzz-corpus/seed-3.las target/fuzz-corpus/seed-6.las
else
    echo "no laspy in $python: las starts without seeds" >&2
fi

status=0
{
    echo "# Fuzzing: ${seconds} s per target, $(date -u +%FT%TZ)"
    echo
    echo "| target | executions | exec/s | coverage (edges) | corpus | crashes |"
    echo "|---|---|---|---|---|---|"
} > "$out/report.md"
for t in "${targets[@]}"; do
    log="$out/$t.log"
    # libFuzzer refuses a corpus folder that does not exist (a target without seeds).
    mkdir -p "target/fuzz-corpus/$t"
    set +e
    cargo +nightly fuzz run -O "$t" "target/fuzz-corpus/$t" -- \
        -max_total_time="$seconds" -max_len=65536 -timeout=10 \
        -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 >"$log" 2>&1
    rc=$?
    set -e
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
    rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo 0)
    corpus=$(find "target/fuzz-corpus/$t" -type f | wc -l)
    crashes=$(find "fuzz/artifacts/$t" -type f 2>/dev/null | wc -l)
    echo "| $t | $execs | $rate | $cov | $corpus | $crashes |" >> "$out/report.md"
    if [ $rc -ne 0 ]; then
        status=1
        echo "fuzz target $t failed (exit $rc), see $log:" >&2
        grep -E 'ERROR|panicked|SUMMARY|Test unit written' "$log" | head -20 >&2 || true
    fi
done
cat "$out/report.md"
exit $status
