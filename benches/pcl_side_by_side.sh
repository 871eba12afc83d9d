#!/usr/bin/env bash
# PCL 1.13 (Debian's libpcl-dev) and pylonloc doing the method's perception steps on
# the same simulated OS0-128 scans, in one run, on this machine. Opt-in (installs
# about 1.4 GB of packages); not part of CI.
#
#   bash benches/pcl_side_by_side.sh [SCANS]     # default 20 scans of the emi flight
#
# Both sides run pinned to core 0, in alternating rounds (PCL_SIDE_BY_SIDE_ROUNDS,
# default 3); the table gives the median over the rounds and each round's ratio.
#
# With PCL_SIDE_BY_SIDE_JSON=FILE it also writes the table as JSON (`pylonloc bench`
# adds it to its report when PCL is installed).
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-20}"
export PYLONLOC_DATA="${PYLONLOC_DATA:-$(realpath ../shared/data)}"
sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo

if ! pkg-config --exists pcl_registration 2>/dev/null; then
  $sudo apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libpcl-dev >/dev/null
fi
if ! command -v g++ >/dev/null || ! command -v pkg-config >/dev/null; then
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends g++ pkg-config >/dev/null
fi
out=target/bench/pcl
mkdir -p "$out/scans"
mods="pcl_common pcl_filters pcl_io pcl_kdtree pcl_search pcl_segmentation pcl_sample_consensus pcl_registration"
g++ -O2 -DNDEBUG -std=c++17 benches/pcl/pcl_perception.cpp -o "$out/pcl_perception" \
  $(pkg-config --cflags --libs $mods) 2>&1 | grep -v "warning" || true

cargo build --release -q
for i in $(seq 0 $((n - 1))); do
  at=$(awk "BEGIN { print 2 + $i * 118 / $n }")
  f="$out/scans/scan_$(printf %03d "$i").pcd"
  [ -f "$f" ] || ./target/release/pylonloc scan --at "$at" --out "$f" >/dev/null
done
model="$PYLONLOC_DATA/ctu_aerialcore/models/three_power_towers/pcd/three_power_towers_wo_sidewires.pcd"
# Built before anything is timed; then the two sides take turns, round after round,
# so that a slow minute of this shared machine falls on both and not on one.
bench=$(cargo bench -q --bench perception --no-run --message-format=json 2>/dev/null |
  python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "perception" and m.get("executable"):
        print(m["executable"])')
rounds="${PCL_SIDE_BY_SIDE_ROUNDS:-3}"
pcl_runs=()
ours_runs=()
for r in $(seq 1 "$rounds"); do
  pcl_runs+=("$(taskset -c 0 "$out/pcl_perception" "$model" "$out"/scans/*.pcd 2>/dev/null)")
  ours_runs+=("$(PYLONLOC_SCANS="$out/scans" taskset -c 0 "$bench" --bench 2>/dev/null | tail -1)")
  echo "round $r: PCL ${pcl_runs[-1]}"
  echo "round $r: pylonloc ${ours_runs[-1]}"
done
python3 - "$rounds" "${pcl_runs[@]}" "${ours_runs[@]}" <<'PY'
import json, os, statistics, sys
k = int(sys.argv[1])
pcl = [json.loads(a) for a in sys.argv[2:2 + k]]
ours = [json.loads(a) for a in sys.argv[2 + k:2 + 2 * k]]
steps = [("filter (voxel, crop, ground)", lambda p: p["voxel_p50_ms"] + p["crop_p50_ms"] + p["ground_p50_ms"], "filter_p50_ms"),
         ("segment (clusters, PCA)", lambda p: p["cluster_p50_ms"] + p["pca_p50_ms"], "segment_p50_ms"),
         ("icp", lambda p: p["icp_p50_ms"], "icp_p50_ms")]
print(f"\n{k} rounds, each side per round: the median over the scans; below, the median over the rounds")
print("\n| step | PCL p50 ms | pylonloc p50 ms | PCL / pylonloc | per round |\n|---|---|---|---|---|")
rows = []
for name, of_pcl, key in steps:
    a = statistics.median(of_pcl(p) for p in pcl)
    b = statistics.median(o[key] for o in ours)
    per = [of_pcl(p) / o[key] for p, o in zip(pcl, ours)]
    rows.append((name, a, b, per))
    print(f"| {name} | {a:.2f} | {b:.2f} | {a / b:.1f}x | {', '.join(f'{x:.2f}x' for x in per)} |")
if os.environ.get("PCL_SIDE_BY_SIDE_JSON"):
    with open(os.environ["PCL_SIDE_BY_SIDE_JSON"], "w") as f:
        json.dump({"rounds": k,
                   "steps": [{"step": n, "pcl_p50_ms": a, "pylonloc_p50_ms": b, "pcl_over_pylonloc": a / b,
                              "per_round": per} for n, a, b, per in rows],
                   "pcl": pcl, "pylonloc": ours}, f, indent=1)
PY
