//! `pylonloc pcap-replay`: sends a pcap's UDP payloads to a host at their recorded
//! timing, as the sensor sent them, so the driver is tested on what a sensor feeds
//! it. Faults on purpose: datagrams dropped or swapped with their successor.

use std::collections::BTreeSet;
use std::net::{ToSocketAddrs, UdpSocket};
use std::path::Path;
use std::time::Instant;

use pylonloc_common::io::log::pcap::{wait_until_due, UdpPcap};

pub struct Faults {
    /// Indices (0-based, among the selected datagrams) not to send.
    pub drop: BTreeSet<u64>,
    /// Indices sent after their successor instead of before it.
    pub swap: BTreeSet<u64>,
}

pub fn run(file: &Path, to: &str, rate: f64, port: u16, faults: &Faults) -> Result<String, String> {
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(format!("--rate {rate}: expected a positive speed-up"));
    }
    let target = to
        .to_socket_addrs()
        .map_err(|e| format!("--to {to}: {e}"))?
        .next()
        .ok_or_else(|| format!("--to {to}: no address"))?;
    let bind = if target.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    };
    let socket = UdpSocket::bind(bind).map_err(|e| format!("bind {bind}: {e}"))?;
    let mut pcap = UdpPcap::open(file).map_err(|e| e.to_string())?;

    let start = Instant::now();
    let (mut first, mut index, mut sent, mut dropped, mut swapped) = (None, 0u64, 0u64, 0u64, 0u64);
    let mut held: Option<Vec<u8>> = None;
    let mut damage = None;
    let mut send = |payload: &[u8]| {
        socket
            .send_to(payload, target)
            .map(|_| sent += 1)
            .map_err(|e| format!("send to {target}: {e}"))
    };
    while let Some(datagram) = pcap.next_datagram() {
        let datagram = match datagram {
            Ok(d) => d,
            Err(e) => {
                // What came before the damage was sent; say where it stopped.
                damage = Some(e.to_string());
                break;
            }
        };
        if port != 0 && datagram.dst.port() != port {
            continue;
        }
        let i = index;
        index += 1;
        if faults.drop.contains(&i) {
            dropped += 1;
            continue;
        }
        let first_ns = *first.get_or_insert(datagram.time_ns);
        wait_until_due(start, first_ns, datagram.time_ns, rate);
        if faults.swap.contains(&i) && held.is_none() {
            held = Some(datagram.payload);
            swapped += 1;
            continue;
        }
        send(&datagram.payload)?;
        if let Some(payload) = held.take() {
            send(&payload)?;
        }
    }
    if let Some(payload) = held.take() {
        send(&payload)?;
    }
    let summary = format!(
        "{}: sent {sent} datagrams to {target} in {:.2} s ({dropped} dropped, {swapped} swapped on purpose; {} records, {} not UDP, {} fragments)",
        file.display(),
        start.elapsed().as_secs_f64(),
        pcap.stats.records,
        pcap.stats.not_udp,
        pcap.stats.fragments
    );
    match damage {
        Some(e) => Err(format!("{summary}; then {e}")),
        None => Ok(summary),
    }
}
