//! Densification: the clusters of the last few scans kept in a world-fixed frame
//! (from each scan's pose) and merged into the current scan's frame, so that ICP
//! sees more of the tower than one scan's sparse rings.

use std::collections::VecDeque;

use crate::msg::{PointXYZI, Pose};

/// Levelled sensor frame -> world, by the pose's position and yaw.
fn to_world(pose: &Pose, p: &PointXYZI) -> [f64; 3] {
    let (s, c) = pose.yaw.sin_cos();
    let (x, y) = (p.x as f64, p.y as f64);
    [
        pose.x + c * x - s * y,
        pose.y + s * x + c * y,
        pose.z + p.z as f64,
    ]
}

fn from_world(pose: &Pose, w: &[f64; 3], intensity: f32) -> PointXYZI {
    let (s, c) = pose.yaw.sin_cos();
    let (dx, dy) = (w[0] - pose.x, w[1] - pose.y);
    PointXYZI::new(
        (c * dx + s * dy) as f32,
        (-s * dx + c * dy) as f32,
        (w[2] - pose.z) as f32,
        intensity,
    )
}

struct Entry {
    seq: u64,
    key: u32,
    points: Vec<([f64; 3], f32)>,
}

/// The clusters of the last `scans` scans, per key (the map tower).
pub struct Densifier {
    scans: u64,
    history: VecDeque<Entry>,
    /// Point buffers of forgotten entries, reused by the next ones: no allocation
    /// per scan once the history is full.
    spare: Vec<Vec<([f64; 3], f32)>>,
    /// The largest cluster stored so far: every buffer is grown to it.
    most: usize,
}

impl Densifier {
    /// Remembers `scans` scans of up to `keys` towers each.
    pub fn new(scans: u32, keys: usize) -> Self {
        // Every buffer the history can hold at once is made now and grown with
        // the largest cluster, so that a scan that keeps more towers than any
        // before it, or retires many at once (a source restarting its seq),
        // costs no allocation.
        let entries = scans.max(1) as usize * keys.clamp(1, crate::msg::MAX_CANDIDATES);
        Self {
            scans: scans.max(1) as u64,
            history: VecDeque::with_capacity(entries),
            spare: (0..entries).map(|_| Vec::new()).collect(),
            most: 0,
        }
    }

    /// Stores `points` (levelled sensor frame at `pose`) of scan `seq` under `key`,
    /// and forgets what is `scans` scans old.
    pub fn add(&mut self, seq: u64, key: u32, pose: &Pose, points: &[PointXYZI]) {
        let (scans, spare) = (self.scans, &mut self.spare);
        self.history.retain_mut(|e| {
            let keep = e.seq + scans > seq && e.seq <= seq;
            if !keep {
                spare.push(std::mem::take(&mut e.points));
            }
            keep
        });
        if points.len() > self.most {
            self.most = points.len();
            for v in &mut self.spare {
                v.clear();
                v.reserve(self.most);
            }
            for e in &mut self.history {
                e.points.reserve(self.most.saturating_sub(e.points.len()));
            }
        }
        let mut stored = self.spare.pop().unwrap_or_default();
        stored.clear();
        stored.reserve(self.most);
        stored.extend(points.iter().map(|p| (to_world(pose, p), p.intensity)));
        self.history.push_back(Entry {
            seq,
            key,
            points: stored,
        });
    }

    /// Every stored point under `key`, in the levelled sensor frame at `pose`.
    pub fn merged_into(&self, key: u32, pose: &Pose, out: &mut Vec<PointXYZI>) {
        out.clear();
        for e in self.history.iter().filter(|e| e.key == key) {
            out.extend(e.points.iter().map(|(w, i)| from_world(pose, w, *i)));
        }
    }

    /// Places the newest scan under `key` again, at `pose` (its own fix, once known).
    pub fn replace_last(&mut self, key: u32, pose: &Pose, points: &[PointXYZI]) {
        if let Some(e) = self.history.iter_mut().rev().find(|e| e.key == key) {
            e.points.clear();
            e.points
                .extend(points.iter().map(|p| (to_world(pose, p), p.intensity)));
        }
    }

    /// Forgets the newest scan under `key` (one that gave no fix is placed by an
    /// uncorrected prior and would smear the next merges).
    pub fn drop_last(&mut self, key: u32) {
        let newest = self.history.iter().rposition(|e| e.key == key);
        if let Some(e) = newest.and_then(|i| self.history.remove(i)) {
            self.spare.push(e.points);
        }
    }

    /// Scans stored under `key`.
    pub fn depth(&self, key: u32) -> usize {
        self.history.iter().filter(|e| e.key == key).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fixed_point_seen_from_moving_poses_merges_onto_itself() {
        let mut d = Densifier::new(3, 1);
        let world = [10.0, 5.0, 2.0];
        for seq in 0..5u64 {
            let pose = Pose {
                x: seq as f64,
                y: -(seq as f64) * 0.5,
                z: 1.0,
                yaw: 0.3 * seq as f64,
                ..Default::default()
            };
            d.add(seq, 7, &pose, &[from_world(&pose, &world, 1.0)]);
            let mut out = Vec::new();
            d.merged_into(7, &pose, &mut out);
            assert_eq!(out.len(), (seq as usize + 1).min(3));
            let here = from_world(&pose, &world, 1.0);
            assert!(out
                .iter()
                .all(|p| (p.x - here.x).abs() < 1e-4 && (p.y - here.y).abs() < 1e-4));
        }
        assert_eq!(d.depth(8), 0);
    }
}
