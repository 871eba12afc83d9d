//! The one tower-fix message a scan publishes: the best valid fix (`best_fix`) with
//! its map tower, or, when no candidate gave one, why. Downstream stages
//! de-duplicate by seq, so a scan never sends two.

use super::tower_localizer::{best_fix, CandidateOutcome, NoFix};
use super::tower_map::TowerMap;
use crate::msg::{FixStatus, TowerFix};

/// The scan's message and, for a valid fix, the index of the candidate that gave
/// it (whose centroid says when the sweep passed the tower).
pub fn scan_fix(map: &TowerMap, outcomes: &[CandidateOutcome]) -> (TowerFix, Option<usize>) {
    let Some((o, fix, tower_id)) = best_fix(outcomes) else {
        // Candidates are largest first: the first a gate rejected says why.
        let status = outcomes
            .iter()
            .find_map(|o| o.rejected.and_then(NoFix::gate))
            .map_or(FixStatus::NoTower, FixStatus::from);
        return (
            TowerFix {
                status,
                ..Default::default()
            },
            None,
        );
    };
    let tower_position = map
        .towers
        .iter()
        .find(|t| t.id == tower_id)
        .map_or([f64::NAN; 3], |t| t.position);
    let inlier_fraction = o.inlier_fraction.unwrap_or(0.0);
    let message = TowerFix {
        status: FixStatus::Valid,
        tower_id,
        tower_position,
        converged: o.converged.unwrap_or(false),
        iterations: o.iterations.unwrap_or(0),
        num_inliers: (inlier_fraction * o.densified_points as f64) as u32,
        x: fix.position[0],
        y: fix.position[1],
        z: fix.position[2],
        yaw: fix.heading,
        covariance: fix.covariance,
        fitness: o.fitness_m2.unwrap_or(f64::MAX),
        inlier_fraction,
        heading_ambiguity: fix.heading_ambiguity,
    };
    (message, Some(o.index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::localize::Rejection;
    use crate::perception::tower_localizer::tests::outcome;
    use crate::perception::tower_map::MapTower;

    fn map() -> TowerMap {
        TowerMap {
            models: Vec::new(),
            towers: vec![MapTower {
                id: 2,
                position: [10.0, 20.0, 0.0],
                yaw: 0.0,
                model: 0,
            }],
        }
    }

    #[test]
    fn a_valid_fix_carries_its_map_tower_and_its_candidate() {
        let loose = outcome(0, Some(1), 0.01, 0.5);
        let tight = outcome(1, Some(2), 0.05, 0.01);
        let (m, index) = scan_fix(&map(), &[loose, tight]);
        assert_eq!(index, Some(1));
        assert_eq!((m.status, m.tower_id), (FixStatus::Valid, 2));
        assert_eq!(m.tower_position, [10.0, 20.0, 0.0]);
        assert_eq!((m.x, m.fitness, m.num_inliers), (1.0, 0.05, 900));
    }

    #[test]
    fn without_a_fix_the_largest_rejected_candidate_says_why() {
        let gated = |i, why| CandidateOutcome {
            fix: None,
            rejected: Some(why),
            ..outcome(i, Some(2), 0.5, 0.0)
        };
        let (m, index) = scan_fix(
            &map(),
            &[
                gated(0, NoFix::NoTowerNear),
                gated(1, NoFix::Gate(Rejection::Fitness)),
                gated(2, NoFix::Gate(Rejection::Inliers)),
            ],
        );
        assert_eq!((m.status, index), (FixStatus::Fitness, None));
        assert_eq!(scan_fix(&map(), &[]).0.status, FixStatus::NoTower);
    }
}
