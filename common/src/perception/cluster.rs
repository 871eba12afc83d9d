//! Euclidean cluster extraction (PCL's EuclideanClusterExtraction): breadth-first
//! growth over neighbours within a radius, found with a k-d tree (kiddo).

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterParams {
    /// Neighbour radius, m.
    pub tolerance_m: f32,
    pub min_points: usize,
    pub max_points: usize,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            tolerance_m: 0.8,
            min_points: 30,
            max_points: 200_000,
        }
    }
}

/// Point indices of every cluster of size within [min_points, max_points], largest first.
pub fn euclidean_clusters(points: &[PointXYZI], params: &ClusterParams) -> Vec<Vec<u32>> {
    if points.is_empty() || params.tolerance_m.is_nan() || params.tolerance_m <= 0.0 {
        return Vec::new();
    }
    let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&coords) else {
        return Vec::new();
    };
    let r2 = params.tolerance_m * params.tolerance_m;
    let mut visited = vec![false; points.len()];
    let mut clusters = Vec::new();
    let mut queue = Vec::new();
    for seed in 0..points.len() {
        if visited[seed] {
            continue;
        }
        visited[seed] = true;
        queue.clear();
        queue.push(seed as u32);
        let mut head = 0;
        while head < queue.len() {
            let q = coords[queue[head] as usize];
            head += 1;
            // Visiting, not collecting: no result Vec per query.
            tree.query(&q)
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .visit(|nb| {
                    let i = nb.item as usize;
                    if !visited[i] {
                        visited[i] = true;
                        queue.push(i as u32);
                    }
                });
        }
        if (params.min_points..=params.max_points).contains(&queue.len()) {
            clusters.push(queue.clone());
        }
    }
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_separated_blobs_make_two_clusters_and_specks_none() {
        let mut pts = Vec::new();
        for i in 0..100 {
            pts.push(PointXYZI::new(
                (i % 10) as f32 * 0.2,
                (i / 10) as f32 * 0.2,
                0.0,
                0.0,
            ));
            pts.push(PointXYZI::new(
                10.0 + (i % 10) as f32 * 0.2,
                (i / 10) as f32 * 0.2,
                0.0,
                0.0,
            ));
        }
        pts.push(PointXYZI::new(50.0, 50.0, 50.0, 0.0));
        let c = euclidean_clusters(
            &pts,
            &ClusterParams {
                tolerance_m: 0.5,
                min_points: 5,
                max_points: 1000,
            },
        );
        assert_eq!(c.len(), 2);
        assert!(c.iter().all(|c| c.len() == 100));
    }
}
