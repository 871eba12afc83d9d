//! Removing the points inside a box (the UAV's own body and propellers).

use crate::invalid::{self, Invalid, Rule};
use crate::msg::PointXYZI;

/// An axis-aligned box in the frame of the cloud, m.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyBox {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl BodyBox {
    /// Finite corners, `min` below `max` on every axis.
    pub fn validate(&self) -> Result<(), Invalid> {
        for a in 0..3 {
            let (lo, hi) = (self.min[a], self.max[a]);
            invalid::finite(&format!("min[{a}]"), lo as f64)?;
            invalid::finite(&format!("max[{a}]"), hi as f64)?;
            if hi < lo {
                let rule = Rule::AtLeast(format!("min[{a}] ({lo})"));
                return Err(Invalid::new(format!("max[{a}]"), hi, rule));
            }
        }
        Ok(())
    }
}

impl Default for BodyBox {
    /// A 1 m quadrotor with the sensor on top: arms and propellers within 0.6 m
    /// sideways and 0.3 m below.
    fn default() -> Self {
        Self {
            min: [-0.6, -0.6, -0.35],
            max: [0.6, 0.6, 0.15],
        }
    }
}

impl BodyBox {
    pub fn contains(&self, p: &PointXYZI) -> bool {
        p.x >= self.min[0]
            && p.x <= self.max[0]
            && p.y >= self.min[1]
            && p.y <= self.max[1]
            && p.z >= self.min[2]
            && p.z <= self.max[2]
    }
}

/// Keeps the finite points outside the box, each passed through `then` on the
/// way (the filter untilts them there, saving a second pass over the cloud);
/// returns how many non-finite points were dropped.
pub fn remove_body_into(
    points: &[PointXYZI],
    body: &BodyBox,
    then: impl Fn(&PointXYZI) -> PointXYZI,
    out: &mut Vec<PointXYZI>,
) -> usize {
    out.clear();
    out.reserve(points.len());
    let mut non_finite = 0;
    for p in points {
        // Most misses of an organised scan are NaN: test that first and cheaply.
        let finite = p.is_finite();
        non_finite += usize::from(!finite);
        if finite && !body.contains(p) {
            out.push(then(p));
        }
    }
    non_finite
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_points_and_nans_go() {
        let pts = [
            PointXYZI::new(0.3, 0.3, -0.1, 0.0),
            PointXYZI::new(5.0, 0.0, 0.0, 0.0),
            PointXYZI::new(f32::NAN, 0.0, 0.0, 0.0),
            PointXYZI::new(0.0, 0.0, f32::INFINITY, 0.0),
        ];
        let mut out = Vec::new();
        assert_eq!(
            remove_body_into(&pts, &BodyBox::default(), |p| *p, &mut out),
            2
        );
        assert_eq!(out, vec![pts[1]]);
    }
}
