#!/usr/bin/env bash
# PCL 1.13 (Debian's libpcl-dev) and pylonloc doing the method's perception steps on
# the same simulated OS0-128 scans, in one run, on this machine. Opt-in (installs
# about 1.4 GB of packages); not part of CI.
#
#   bash benches/pcl_side_by_side.sh [SCANS]     # default 20 scans of the emi flight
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
pcl_json=$(taskset -c 0 "$out/pcl_perception" "$model" "$out"/scans/*.pcd)
ours_json=$(PYLONLOC_SCANS="$out/scans" taskset -c 0 cargo bench -q --bench perception 2>/dev/null | tail -1)
echo "PCL:      $pcl_json"
echo "pylonloc: $ours_json"
python3 - "$pcl_json" "$ours_json" <<'PY'
import json, sys
pcl, ours = json.loads(sys.argv[1]), json.loads(sys.argv[2])
pf = pcl["voxel_p50_ms"] + pcl["crop_p50_ms"] + pcl["ground_p50_ms"]
ps = pcl["cluster_p50_ms"] + pcl["pca_p50_ms"]
rows = [("filter (voxel, crop, ground)", pf, ours["filter_p50_ms"]),
        ("segment (clusters, PCA)", ps, ours["segment_p50_ms"]),
        ("icp", pcl["icp_p50_ms"], ours["icp_p50_ms"])]
print("\n| step | PCL p50 ms | pylonloc p50 ms | PCL / pylonloc |\n|---|---|---|---|")
for name, a, b in rows:
    print(f"| {name} | {a:.2f} | {b:.2f} | {a / b:.1f}x |")
import os
if os.environ.get("PCL_SIDE_BY_SIDE_JSON"):
    with open(os.environ["PCL_SIDE_BY_SIDE_JSON"], "w") as f:
        json.dump({"steps": [{"step": n, "pcl_p50_ms": a, "pylonloc_p50_ms": b, "pcl_over_pylonloc": a / b}
                             for n, a, b in rows], "pcl": pcl, "pylonloc": ours}, f, indent=1)
PY
