//! Lidar packets of each profile into the frame assembler: the real packets of
//! two frames (around the frame-id rollover), delivered in an order the input
//! picks, each possibly dropped, repeated, truncated or with a byte changed; and
//! raw input bytes as packets. Frames or counted errors, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pylonloc_common::ouster::encode::{frame_packets, plain_sensor};
use pylonloc_common::ouster::{FrameAssembler, LidarProfile, PacketFormat};

fuzz_target!(|data: &[u8]| {
    let Some((&choice, ops)) = data.split_first() else {
        return;
    };
    let profile = match choice % 4 {
        0 => LidarProfile::Legacy,
        1 => LidarProfile::Rng19Rfl8Sig16Nir16,
        2 => LidarProfile::Rng19Rfl8Sig16Nir16Dual,
        _ => LidarProfile::Rng15Rfl8Nir8,
    };
    let beams = [16, 32, 64, 128][usize::from(choice / 4) % 4];
    let info = plain_sensor(profile, 512, beams);
    let format = PacketFormat::for_sensor(&info);
    let mut assembler = FrameAssembler::new(&info);
    let mut frames = 0usize;
    let mut deliver = |packet: &[u8]| {
        if let Ok(p) = format.parse(packet) {
            for column in p.columns() {
                let _ = (column.timestamp(), column.measurement_id(), column.status());
                for pixel in column.pixels() {
                    let _ = pixel;
                }
            }
        }
        let _ = assembler.push(packet, &mut |frame| {
            assert_eq!(frame.width, 512);
            frames += 1;
        });
    };
    if choice >= 128 {
        for packet in ops.chunks(format.packet_bytes.max(1)) {
            deliver(packet);
        }
        return;
    }
    let range: Vec<u32> = (0..512 * beams).map(|i| 1000 + i as u32 % 7000).collect();
    let mut packets = frame_packets(&info, u16::MAX, 0, &range);
    packets.extend(frame_packets(&info, 0, info.frame_period_ns(), &range));
    packets.extend(frame_packets(&info, 1, 2 * info.frame_period_ns(), &range));
    for op in ops.chunks(4) {
        let [index, kind, at, value] = [0, 1, 2, 3].map(|i| op.get(i).copied().unwrap_or(0));
        let packet = &packets[usize::from(index) % packets.len()];
        match kind % 4 {
            0 => deliver(packet),
            1 => {
                let mut p = packet.clone();
                let at = (usize::from(at) * 97 + usize::from(value)) % p.len();
                p[at] ^= value | 1;
                deliver(&p);
            }
            2 => deliver(&packet[..usize::from(at) * packet.len() / 256]),
            _ => {
                deliver(packet);
                deliver(packet);
            }
        }
    }
});
