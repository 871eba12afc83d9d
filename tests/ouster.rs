//! The Ouster driver on real packets (ouster-sdk's test recordings under
//! `$PYLONLOC_DATA/ouster/`), checked against the digests the vendor's own SDK tests
//! assert. Skips with a message when the data folder is absent.

mod support;

use std::path::{Path, PathBuf};
use std::time::Duration;

use md5::{Digest, Md5};
use pylonloc_common::io::log::pcap::UdpPcap;
use pylonloc_common::ouster::{Field, Frame, FrameAssembler, SensorInfo};
use support::data;

/// Every lidar datagram (port 7502) of a recording, in capture order.
fn lidar_payloads(pcap: &Path) -> Vec<Vec<u8>> {
    let mut reader = UdpPcap::open(pcap).unwrap();
    let mut out = Vec::new();
    while let Some(d) = reader.next_datagram() {
        let d = d.unwrap();
        if d.dst.port() == 7502 {
            out.push(d.payload);
        }
    }
    out
}

fn frames(info: &SensorInfo, payloads: &[Vec<u8>]) -> Vec<Frame> {
    let mut asm = FrameAssembler::new(info);
    let mut frames = Vec::new();
    for p in payloads {
        asm.push(p, &mut |f| frames.push(f.clone())).unwrap();
    }
    asm.flush(&mut |f| frames.push(f.clone()));
    frames
}

fn md5_hex(bytes: &[u8]) -> String {
    Md5::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A field image at the width ouster-sdk keeps it, little-endian, row-major.
fn field_bytes(frame: &Frame, info: &SensorInfo, field: Field) -> Vec<u8> {
    let width = info.profile.field_bytes(field).unwrap();
    let values: Vec<u32> = match field {
        Field::Range => frame.range_mm.clone(),
        Field::Reflectivity => frame.reflectivity.iter().map(|v| u32::from(*v)).collect(),
        Field::Signal => frame.signal.iter().map(|v| u32::from(*v)).collect(),
        Field::NearIr => frame.near_ir.iter().map(|v| u32::from(*v)).collect(),
    };
    values
        .iter()
        .flat_map(|v| v.to_le_bytes()[..width].to_vec())
        .collect()
}

/// The OS-0-128 recording, its metadata and the SDK's digests of it.
fn os0_recording() -> Option<(PathBuf, SensorInfo, serde_json::Value)> {
    let pcap = data("ouster/OS-0-128-U1_v2.3.0_1024x10.pcap")?;
    let digest = data("ouster/OS-0-128-U1_v2.3.0_1024x10_digest.json")?;
    let info = SensorInfo::from_file(&pcap.with_extension("json")).unwrap();
    let digest = serde_json::from_str(&std::fs::read_to_string(digest).unwrap()).unwrap();
    Some((pcap, info, digest))
}

#[test]
fn os0_frame_matches_the_vendor_sdk_digests() {
    let Some((pcap, info, digest)) = os0_recording() else {
        return;
    };
    let expected = &digest["scans"][0];

    let payloads = lidar_payloads(&pcap);
    assert_eq!(payloads.len(), 64);
    let frames = frames(&info, &payloads);
    assert_eq!(frames.len(), 1);
    let frame = &frames[0];
    assert!(
        frame.is_complete(),
        "{} columns missing",
        frame.missing_columns()
    );
    assert_eq!(
        frame.frame_id.to_string(),
        expected["FRAME_ID"].as_str().unwrap()
    );

    let u64s = |v: &[u64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>();
    let status: Vec<u64> = frame.status.iter().map(|s| u64::from(*s)).collect();
    let mids: Vec<u8> = frame
        .measurement_id
        .iter()
        .flat_map(|m| m.to_le_bytes())
        .collect();
    let got = [
        ("TIMESTAMP", md5_hex(&u64s(&frame.timestamp))),
        ("STATUS", md5_hex(&u64s(&status))),
        ("MEASUREMENT_ID", md5_hex(&mids)),
        ("RANGE", md5_hex(&field_bytes(frame, &info, Field::Range))),
        (
            "REFLECTIVITY",
            md5_hex(&field_bytes(frame, &info, Field::Reflectivity)),
        ),
        (
            "NEAR_IR",
            md5_hex(&field_bytes(frame, &info, Field::NearIr)),
        ),
    ];
    for (name, md5) in got {
        assert_eq!(md5, expected[name].as_str().unwrap(), "{name}");
    }
}

#[test]
fn os0_packets_match_the_vendor_sdk_packet_digests() {
    let Some((pcap, info, digest)) = os0_recording() else {
        return;
    };
    let expected = &digest["packet_hash"];
    let format = pylonloc_common::ouster::PacketFormat::for_sensor(&info);
    let ppc = info.pixels_per_column;
    let mut hashes: std::collections::BTreeMap<&str, Md5> = Default::default();
    for payload in lidar_payloads(&pcap) {
        let packet = format.parse(&payload).unwrap();
        let columns: Vec<_> = packet.columns().collect();
        let mut put = |name, bytes: Vec<u8>| hashes.entry(name).or_default().update(bytes);
        put(
            "TIMESTAMP",
            columns
                .iter()
                .flat_map(|c| c.timestamp().to_le_bytes())
                .collect(),
        );
        put(
            "MEASUREMENT_ID",
            columns
                .iter()
                .flat_map(|c| c.measurement_id().to_le_bytes())
                .collect(),
        );
        put(
            "STATUS",
            columns
                .iter()
                .flat_map(|c| c.status().to_le_bytes())
                .collect(),
        );
        put(
            "ENCODER_COUNT",
            columns
                .iter()
                .flat_map(|c| c.encoder_count().to_le_bytes())
                .collect(),
        );
        // Channel fields: a pixels x columns image per packet, at the SDK's width.
        let pixels: Vec<Vec<_>> = columns.iter().map(|c| c.pixels().collect()).collect();
        let image = |width: usize, get: &dyn Fn(&pylonloc_common::ouster::packet::Pixel) -> u32| {
            let mut out = Vec::new();
            for p in 0..ppc {
                for column in &pixels {
                    out.extend_from_slice(&get(&column[p]).to_le_bytes()[..width]);
                }
            }
            out
        };
        put("RANGE", image(4, &|p| p.range_mm));
        put("REFLECTIVITY", image(1, &|p| u32::from(p.reflectivity)));
        put("NEAR_IR", image(2, &|p| u32::from(p.near_ir)));
    }
    for (name, md5) in hashes {
        let got: String = md5.finalize().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(got, expected[name].as_str().unwrap(), "{name}");
    }
}

/// Frame k of the OS-1-128 recording in frame 0's coordinates, from the reference
/// poses (KITTI: row-major 3x4 [R|t] per line, the first the identity).
fn kitti_poses(path: &Path) -> Vec<nalgebra::Matrix4<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let mut m = nalgebra::Matrix4::identity();
            for r in 0..3 {
                for c in 0..4 {
                    m[(r, c)] = v[r * 4 + c];
                }
            }
            m
        })
        .collect()
}

#[test]
fn os1_frames_registered_with_6dof_icp_reproduce_the_reference_poses() {
    use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion};
    use pylonloc_common::msg::PointXYZI;
    use pylonloc_common::ouster::{Intensity, XyzLut};
    use pylonloc_common::perception::icp::{align, Dof, IcpParams, IcpTarget, Metric};
    use pylonloc_common::perception::voxel::{voxel_downsample, VoxelParams};

    let (Some(pcap), Some(poses)) = (
        data("ouster/OS-1-128_v2.3.0_1024x10_lb_n3.pcap"),
        data("ouster/OS-1-128_v2.3.0_1024x10_lb_n3_poses_kitti.txt"),
    ) else {
        return;
    };
    let info =
        SensorInfo::from_file(&data("ouster/OS-1-128_v2.3.0_1024x10.json").unwrap()).unwrap();
    let frames = frames(&info, &lidar_payloads(&pcap));
    assert_eq!(frames.len(), 3);
    assert!(frames.iter().all(Frame::is_complete));
    let poses = kitti_poses(&poses);

    let lut = XyzLut::new(&info);
    let clouds: Vec<Vec<PointXYZI>> = frames
        .iter()
        .map(|f| {
            let mut cloud = vec![PointXYZI::default(); lut.points()];
            lut.project(f, Intensity::Reflectivity, &mut cloud);
            // Returns closer than the sensor's minimum range are the vehicle itself.
            let kept: Vec<_> = cloud
                .into_iter()
                .filter(|p| p.is_finite() && (p.x * p.x + p.y * p.y + p.z * p.z) > 1.0)
                .collect();
            voxel_downsample(
                &kept,
                &VoxelParams {
                    leaf_m: 0.1,
                    min_points: 1,
                },
            )
        })
        .collect();
    let target = IcpTarget::new(&clouds[0], 10).unwrap();
    for k in 1..3 {
        let mut pose = Isometry3::identity();
        // Coarse to fine, as odometry pipelines register consecutive scans.
        for max_correspondence_m in [1.0, 0.3, 0.1] {
            pose = align(
                &clouds[k],
                &target,
                &pose,
                &IcpParams {
                    dof: Dof::Full,
                    metric: Metric::PointToPlane,
                    max_iterations: 50,
                    max_correspondence_m,
                    translation_epsilon_m: 1e-5,
                    rotation_epsilon_rad: 1e-6,
                    one_pair_per_target: false,
                },
            )
            .transform;
        }
        let want = poses[k];
        let want_t = Translation3::new(want[(0, 3)], want[(1, 3)], want[(2, 3)]);
        let want_r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            want.fixed_view::<3, 3>(0, 0).into_owned(),
        ));
        let error = Isometry3::from_parts(want_t, want_r).inverse() * pose;
        let (dt, dr) = (
            error.translation.vector.norm(),
            error.rotation.angle().to_degrees(),
        );
        eprintln!(
            "frame {k}: ICP t = {:.4?}, reference {:.4?}: error {:.4} m, {:.4} deg",
            pose.translation.vector.as_slice(),
            want_t.vector.as_slice(),
            dt,
            dr
        );
        assert!(
            dt <= 0.02 && dr <= 0.2,
            "frame {k}: {dt:.4} m, {dr:.4} deg off"
        );
    }
}

/// The organised clouds a frame stream gives, projected by the library directly.
fn clouds(info: &SensorInfo, payloads: &[Vec<u8>]) -> Vec<Vec<pylonloc_common::msg::PointXYZI>> {
    use pylonloc_common::ouster::{Intensity, XyzLut};
    let lut = XyzLut::new(info);
    frames(info, payloads)
        .iter()
        .map(|f| {
            let mut cloud = vec![pylonloc_common::msg::PointXYZI::default(); lut.points()];
            lut.project(f, Intensity::Reflectivity, &mut cloud);
            cloud
        })
        .collect()
}

/// The clouds the sink wrote, in seq order.
fn dumped(dir: &Path) -> Vec<(u64, Vec<[f32; 3]>)> {
    let mut out: Vec<(u64, Vec<[f32; 3]>)> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| {
                    let path = e.ok()?.path();
                    let seq = path.file_stem()?.to_str()?.parse().ok()?;
                    Some((
                        seq,
                        pylonloc_common::io::cloud::pcd::read_xyz(&path).unwrap(),
                    ))
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort_by_key(|c| c.0);
    out
}

/// Same point, NaN equal to NaN.
fn same(a: &[f32; 3], b: &pylonloc_common::msg::PointXYZI) -> bool {
    let eq = |x: f32, y: f32| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
    eq(a[0], b.x) && eq(a[1], b.y) && eq(a[2], b.z)
}

/// The ouster stage (`params`, TOML) into a sink that dumps every cloud.
fn ouster_launch(params: &str) -> String {
    support::LaunchFile::new()
        .topic("scan", "cloud")
        .topic("fcu", "odometry")
        .stage("ouster", "ouster", &[("fcu", "fcu")], &[("scan", "scan")])
        .set("stages.ouster.ends_run", true)
        .params("ouster", params)
        .stage("sink", "sink", &[("in", "scan")], &[])
        .params(
            "sink",
            "seq_log = \"{dir}/seq.log\"\ndump_dir = \"{dir}/clouds\"",
        )
        .text()
}

/// The ouster stage's parameters that play `pcap` back, stamped by the sensor's clock.
fn played_back(meta: &Path, pcap: &Path) -> String {
    format!(
        "metadata = \"{}\"\npcap = \"{}\"\nclock = \"sensor\"",
        meta.display(),
        pcap.display()
    )
}

/// The three-frame OS-1-128 recording and its metadata.
fn os1_recording() -> Option<(PathBuf, PathBuf)> {
    Some((
        data("ouster/OS-1-128_v2.3.0_1024x10_lb_n3.pcap")?,
        data("ouster/OS-1-128_v2.3.0_1024x10.json")?,
    ))
}

#[test]
fn ouster_stage_publishes_a_recording_as_the_library_decodes_it() {
    let Some((pcap, meta)) = os1_recording() else {
        return;
    };
    support::build_stage_binaries();
    let toml = ouster_launch(&played_back(&meta, &pcap));
    let mut p = support::Pipeline::spawn("ouster_pcap", &toml, &[]);
    assert!(p.wait_exit(Duration::from_secs(60)).success());
    let info = SensorInfo::from_file(&meta).unwrap();
    let want = clouds(&info, &lidar_payloads(&pcap));
    let got = dumped(&p.path("clouds"));
    assert_eq!(got.len(), 3, "clouds published");
    let seqs: Vec<u64> = got.iter().map(|c| c.0).collect();
    support::assert_contiguous(&seqs);
    for ((_, g), w) in got.iter().zip(&want) {
        assert_eq!(g.len(), 1024 * 128);
        let differ = g.iter().zip(w).filter(|(a, b)| !same(a, b)).count();
        assert_eq!(
            differ, 0,
            "points that differ from the library's projection"
        );
    }
}

#[test]
fn recorded_returns_of_the_real_os0_frame_match_the_vendor_sdk_digests() {
    let Some((pcap, info, digest)) = os0_recording() else {
        return;
    };
    let Some(python) = support::python_with(&["mcap", "mcap_ros2", "numpy"]) else {
        return;
    };
    let meta = pcap.with_extension("json");
    let toml = support::LaunchFile::new()
        .set("pipeline.stop_timeout_ms", 5000)
        .topic("scan", "cloud")
        .topic("returns", "returns")
        .topic("fcu", "odometry")
        .stage(
            "ouster",
            "ouster",
            &[("fcu", "fcu")],
            &[("scan", "scan"), ("returns", "returns")],
        )
        .set("stages.ouster.ends_run", true)
        .params("ouster", &played_back(&meta, &pcap))
        .stage(
            "record",
            "record",
            &[("scan", "scan"), ("returns", "returns")],
            &[],
        )
        .params("record", "file = \"{dir}/returns.mcap\"")
        .text();
    let mut p = support::Pipeline::spawn("ouster_returns", &toml, &[]);
    assert!(p.wait_exit(Duration::from_secs(60)).success());

    // Decoded by Foxglove's reader and numpy, restaggered with the metadata: the
    // images ouster-sdk's own tests hash.
    let widths = |f: Field| info.profile.field_bytes(f).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/returns_digest.py");
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(p.path("returns.mcap"))
        .arg("/uav1/pylonloc/returns")
        .arg("/uav1/pylonloc/scan")
        .arg(&meta)
        .arg(format!("RANGE={}", widths(Field::Range)))
        .arg(format!("REFLECTIVITY={}", widths(Field::Reflectivity)))
        .arg(format!("NEAR_IR={}", widths(Field::NearIr)))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let frames: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(frames.len(), 1, "{stdout}");
    let got = &frames[0];
    assert_eq!(
        (got["width"].as_u64(), got["height"].as_u64()),
        (Some(1024), Some(128))
    );
    assert_eq!(got["rings_are_rows"], true);
    assert_eq!(got["columns_timed_alike"], true);
    // Pixel i of the returns is point i of the cloud: a point exactly where a range is.
    assert_eq!(got["aligned_with_scan"], true);
    let expected = &digest["scans"][0];
    for name in ["RANGE", "REFLECTIVITY", "NEAR_IR", "TIMESTAMP"] {
        assert_eq!(got[name], expected[name], "{name}");
    }
}

#[test]
fn udp_loopback_with_packets_dropped_and_reordered_loses_only_the_dropped_columns() {
    let Some((pcap, meta)) = os1_recording() else {
        return;
    };
    support::build_stage_binaries();
    let port = support::free_udp_port();
    let toml = ouster_launch(&format!(
        "metadata = \"{}\"\nbind = \"127.0.0.1:{port}\"",
        meta.display()
    ));
    let mut p = support::Pipeline::spawn("ouster_udp", &toml, &[]);
    // The sink counts as running only once it has a cloud: wait for the listener.
    p.wait_for("the ouster stage listening", Duration::from_secs(30), |s| {
        support::Pipeline::stage(s, "ouster")["state"] == "running"
    });
    // Packet 10 of frame 0 and packet 36 of frame 1 lost; two pairs swapped.
    let (drop, swap) = ([10usize, 64 + 36], [20usize, 64 + 50]);
    let replay = std::process::Command::new(support::PYLONLOC)
        .args([
            "pcap-replay",
            pcap.to_str().unwrap(),
            "--to",
            &format!("127.0.0.1:{port}"),
        ])
        .args(["--drop", &format!("{},{}", drop[0], drop[1])])
        .args(["--swap", &format!("{},{}", swap[0], swap[1])])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let summary = String::from_utf8_lossy(&replay.stdout);
    assert!(summary.contains("sent 190 datagrams"), "{summary}");
    p.wait_for("three clouds", Duration::from_secs(20), |_| {
        dumped(&p.path("clouds")).len() >= 3
    });
    p.stop();

    let info = SensorInfo::from_file(&meta).unwrap();
    let all = lidar_payloads(&pcap);
    let full = clouds(&info, &all);
    let kept: Vec<Vec<u8>> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| !drop.contains(i))
        .map(|(_, p)| p.clone())
        .collect();
    let want = clouds(&info, &kept);
    let got = dumped(&p.path("clouds"));
    assert_eq!(got.len(), 3);
    for (k, ((_, g), w)) in got.iter().zip(&want).enumerate() {
        let differ = g.iter().zip(w).filter(|(a, b)| !same(a, b)).count();
        assert_eq!(
            differ, 0,
            "frame {k}: points that differ from the decode without the dropped packets"
        );
        // What is lost is exactly the dropped packets' 16 columns x 128 beams.
        let lost = w
            .iter()
            .zip(&full[k])
            .filter(|(a, b)| a.is_finite() != b.is_finite())
            .count();
        let lost_returns = full[k]
            .iter()
            .zip(w)
            .filter(|(f, w)| f.is_finite() && !w.is_finite())
            .count();
        assert_eq!(lost, lost_returns, "frame {k}: only returns can be lost");
        if k < 2 {
            assert!(
                lost > 0 && lost <= 16 * 128,
                "frame {k}: {lost} points lost"
            );
        } else {
            assert_eq!(lost, 0, "frame 2 was sent whole");
        }
    }
}

#[test]
fn truncated_pcap_yields_the_intact_datagrams_then_names_record_and_offset() {
    let Some(pcap) = data("ouster/OS-0-128-U1_v2.3.0_1024x10.pcap") else {
        return;
    };
    let bytes = std::fs::read(&pcap).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.pcap");
    // Cut inside the 11th record: walk the record headers (16 bytes, the captured
    // length at +8) to where it starts.
    let mut start = 24;
    for _ in 0..10 {
        let len = u32::from_le_bytes(bytes[start + 8..start + 12].try_into().unwrap());
        start += 16 + len as usize;
    }
    std::fs::write(&cut, &bytes[..start + 16 + 100]).unwrap();
    let mut reader = UdpPcap::open(&cut).unwrap();
    let (mut ok, mut error) = (0, None);
    while let Some(d) = reader.next_datagram() {
        match d {
            Ok(_) => ok += 1,
            Err(e) => error = Some(e.to_string()),
        }
    }
    assert_eq!(ok, 10, "intact datagrams before the damage");
    let error = error.expect("the damage is reported");
    assert!(
        error.contains("cut.pcap")
            && error.contains("record 11")
            && error.contains(&format!("byte {start}")),
        "{error}"
    );
}

#[test]
fn metadata_that_does_not_match_the_packets_is_counted_not_decoded() {
    let Some(pcap) = data("ouster/OS-0-128-U1_v2.3.0_1024x10.pcap") else {
        return;
    };
    let mut info = SensorInfo::from_file(&pcap.with_extension("json")).unwrap();
    // The packets are RNG15_RFL8_NIR8; claim single return.
    info.profile = pylonloc_common::ouster::LidarProfile::Rng19Rfl8Sig16Nir16;
    let mut asm = FrameAssembler::new(&info);
    let payloads = lidar_payloads(&pcap);
    let mut frames = 0;
    let errors: Vec<String> = payloads
        .iter()
        .filter_map(|p| asm.push(p, &mut |_| frames += 1).err())
        .map(|e| e.to_string())
        .collect();
    assert_eq!(errors.len(), payloads.len());
    assert!(
        errors[0].contains("8448 bytes") && errors[0].contains("24832"),
        "{}",
        errors[0]
    );
    assert_eq!((asm.stats.bad_packets, frames), (64, 0));

    let bad = std::fs::read_to_string(pcap.with_extension("json"))
        .unwrap()
        .replace("\"columns_per_frame\": 1024", "\"columns_per_frame\": 1000");
    let e = SensorInfo::from_json(&bad, "os0.json")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("os0.json: ") && e.contains("columns_per_frame 1000"),
        "{e}"
    );
}
