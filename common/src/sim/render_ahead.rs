//! Renders the next scan on a thread of its own while the flight goes on
//! publishing flight-controller samples at 100 Hz.

use std::sync::mpsc;
use std::sync::Arc;

use super::simulation::Simulation;
use crate::msg::PointXYZI;

pub struct ScanWorker {
    sim: Arc<Simulation>,
    requests: mpsc::Sender<(u64, Vec<PointXYZI>)>,
    results: mpsc::Receiver<(u64, Vec<PointXYZI>)>,
    pending: Option<u64>,
    spare: Vec<Vec<PointXYZI>>,
}

impl ScanWorker {
    pub fn start(sim: Arc<Simulation>) -> Self {
        let (requests, inbox) = mpsc::channel::<(u64, Vec<PointXYZI>)>();
        let (outbox, results) = mpsc::channel();
        let worker_sim = sim.clone();
        std::thread::spawn(move || {
            for (k, mut buffer) in inbox {
                buffer.resize(worker_sim.lidar.points_per_scan(), PointXYZI::default());
                worker_sim.scan_into(k, &mut buffer);
                if outbox.send((k, buffer)).is_err() {
                    break;
                }
            }
        });
        let mut worker = Self {
            sim,
            requests,
            results,
            pending: None,
            spare: Vec::new(),
        };
        worker.request(0);
        worker
    }

    pub fn request(&mut self, k: u64) {
        if self.pending.is_some() || k >= self.sim.scans() {
            return;
        }
        let buffer = self.spare.pop().unwrap_or_default();
        if self.requests.send((k, buffer)).is_ok() {
            self.pending = Some(k);
        }
    }

    /// Scan k: the prefetched one if it is k, else rendered here and now.
    pub fn take(&mut self, k: u64) -> Vec<PointXYZI> {
        if let Some(pending) = self.pending.take() {
            if let Ok((done, buffer)) = self.results.recv() {
                if done == k && pending == k {
                    return buffer;
                }
                self.spare.push(buffer);
            }
        }
        let mut buffer = self.spare.pop().unwrap_or_default();
        buffer.resize(self.sim.lidar.points_per_scan(), PointXYZI::default());
        self.sim.scan_into(k, &mut buffer);
        buffer
    }

    pub fn recycle(&mut self, buffer: Vec<PointXYZI>) {
        self.spare.push(buffer);
    }
}
