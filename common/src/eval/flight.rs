//! The accuracy of one flight: the fused and the GPS-only estimates and the
//! tower fixes against ground truth (horizontal, per axis, heading, rpg's
//! relative errors), and the plots a person looks at.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::metrics::Stats;
use super::plot::{self, Boxes, Panel, PlotError, Series};
use super::rpe::{path_length, relative_errors_at, subtrajectory_lengths};
use super::tum::{associate, Stamped};
use crate::angle::wrap;

/// A pose paired with the ground truth at the same instant.
pub type Paired = (Stamped, Stamped);

/// A valid tower fix as the eval stage saw it.
#[derive(Debug, Clone, Copy)]
pub struct FixSample {
    pub pose: Stamped,
    pub tower_id: u32,
    pub tower: [f64; 3],
}

/// rpg's relative translation and yaw error at one sub-trajectory length.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Relative {
    pub length_m: f64,
    pub trans_m: Stats,
    pub yaw_deg: Stats,
    #[serde(skip)]
    pub trans_samples: Vec<f64>,
}

/// Errors of one estimate (fused, GPS-only or the fixes themselves).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Errors {
    /// Horizontal distance, m.
    pub horizontal_m: Stats,
    /// Signed estimate minus truth per axis, m: the mean is the bias.
    pub x_m: Stats,
    pub y_m: Stats,
    pub z_m: Stats,
    /// Absolute wrapped heading error, deg.
    pub heading_deg: Stats,
    pub relative: Vec<Relative>,
    /// (t, x, y, z, heading) errors over time, for the plots.
    #[serde(skip)]
    pub series: Vec<[f64; 5]>,
}

impl Errors {
    /// Errors of `pairs` (estimate, truth); relative errors at `lengths` (m).
    pub fn of(pairs: &[Paired], lengths: &[f64]) -> Self {
        let series: Vec<[f64; 5]> = pairs
            .iter()
            .map(|(e, t)| {
                [
                    t.t,
                    e.p[0] - t.p[0],
                    e.p[1] - t.p[1],
                    e.p[2] - t.p[2],
                    wrap(e.rpy[2] - t.rpy[2]).to_degrees(),
                ]
            })
            .collect();
        let column = |k: usize| series.iter().map(|s| s[k]).collect::<Vec<_>>();
        let horizontal: Vec<f64> = series.iter().map(|s| s[1].hypot(s[2])).collect();
        let heading: Vec<f64> = series.iter().map(|s| s[4].abs()).collect();
        let truth: Vec<_> = pairs.iter().map(|(_, t)| t.isometry()).collect();
        let est: Vec<_> = pairs.iter().map(|(e, _)| e.isometry()).collect();
        let relative = relative_errors_at(&truth, &est, lengths)
            .into_iter()
            .map(|(length_m, r)| Relative {
                length_m,
                trans_m: Stats::of(&r.trans_m),
                yaw_deg: Stats::of(&r.yaw_deg),
                trans_samples: r.trans_m,
            })
            .collect();
        Self {
            horizontal_m: Stats::of(&horizontal),
            x_m: Stats::of(&column(1)),
            y_m: Stats::of(&column(2)),
            z_m: Stats::of(&column(3)),
            heading_deg: Stats::of(&heading),
            relative,
            series,
        }
    }
}

fn xy<'a>(poses: impl Iterator<Item = &'a Stamped>) -> Vec<(f64, f64)> {
    poses.map(|s| (s.p[0], s.p[1])).collect()
}

/// Everything the eval stage recorded of a flight.
#[derive(Debug, Clone, Default)]
pub struct Flight {
    pub truth: Vec<Stamped>,
    pub fused: Vec<Paired>,
    pub gps_only: Vec<Paired>,
    pub fixes: Vec<FixSample>,
}

/// The flight's errors, ready for `summary.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlightErrors {
    /// rpg's sub-trajectory lengths: 10-50 % of the ground truth's path length.
    pub relative_lengths_m: Vec<f64>,
    pub fused: Errors,
    pub gps_only: Errors,
    /// The valid tower fixes against ground truth at their stamps (when the sweep
    /// passed the tower).
    pub fixes: Errors,
    pub heading_hold: HeadingHold,
}

/// How the fused heading holds once the towers have given it: between fixes it
/// rests on the gyro and the compass, which the towers disturb most.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct HeadingHold {
    /// The largest fused heading error from a second after the first valid fix,
    /// deg. Before it the heading is the compass's; and the first fix reaches the
    /// filter up to a scan period after its capture, when the estimates it would
    /// have corrected are already published.
    pub max_once_localised_deg: f64,
    /// The longest time between two valid fixes after the first, s.
    pub longest_fix_gap_s: f64,
}

impl HeadingHold {
    pub fn of(fused: &[Paired], fixes: &[FixSample]) -> Self {
        let mut stamps: Vec<f64> = fixes.iter().map(|f| f.pose.t).collect();
        stamps.sort_by(f64::total_cmp);
        let first = stamps.first().copied().unwrap_or(f64::INFINITY) + 1.0;
        let max = fused
            .iter()
            .filter(|(e, _)| e.t >= first)
            .map(|(e, t)| wrap(e.rpy[2] - t.rpy[2]).to_degrees().abs())
            .fold(f64::NAN, f64::max);
        let gap = stamps
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::NAN, f64::max);
        Self {
            max_once_localised_deg: max,
            longest_fix_gap_s: gap,
        }
    }
}

impl Flight {
    /// The valid fixes' poses, in time order.
    pub fn fix_poses(&self) -> Vec<Stamped> {
        let mut poses: Vec<Stamped> = self.fixes.iter().map(|f| f.pose).collect();
        poses.sort_by(|a, b| a.t.total_cmp(&b.t));
        poses
    }

    /// Fixes paired with the truth sample nearest their stamp (the
    /// truth comes at 100 Hz, so within 5 ms).
    pub fn fixes_paired(&self) -> Vec<Paired> {
        let poses = self.fix_poses();
        associate(&poses, &self.truth, 0.0051)
            .into_iter()
            .map(|(i, j)| (poses[i], self.truth[j]))
            .collect()
    }

    pub fn errors(&self) -> FlightErrors {
        let positions: Vec<Vector3<f64>> = self.truth.iter().map(|s| Vector3::from(s.p)).collect();
        let length = path_length(&positions);
        let lengths = subtrajectory_lengths(length);
        FlightErrors {
            fused: Errors::of(&self.fused, &lengths),
            gps_only: Errors::of(&self.gps_only, &lengths),
            // Fixes come at 10 Hz from scattered scans: relative errors between
            // them say little, the absolute ones are what matters.
            fixes: Errors::of(&self.fixes_paired(), &[]),
            heading_hold: HeadingHold::of(&self.fused, &self.fixes),
            relative_lengths_m: lengths,
        }
    }

    /// The map towers the fixes came from, by id.
    fn towers(&self) -> Vec<(u32, [f64; 2])> {
        let mut towers: Vec<(u32, [f64; 2])> = self
            .fixes
            .iter()
            .map(|f| (f.tower_id, [f.tower[0], f.tower[1]]))
            .collect();
        towers.sort_by_key(|t| t.0);
        towers.dedup_by_key(|t| t.0);
        towers
    }

    /// Writes the flight's plots into `dir`; returns their paths.
    pub fn plot(&self, dir: &Path, errors: &FlightErrors) -> Result<Vec<PathBuf>, PlotError> {
        let truth = xy(self.truth.iter());
        let gps = xy(self.gps_only.iter().map(|p| &p.0));
        let fused = xy(self.fused.iter().map(|p| &p.0));
        let fixes = xy(self.fixes.iter().map(|f| &f.pose));
        let mut written = Vec::new();

        let path = dir.join("top_view.png");
        plot::top_view(
            &path,
            "Top view: ground truth, GPS-only and fused estimates",
            &[
                Series {
                    label: "ground truth",
                    color: plot::TRUTH,
                    points: &truth,
                },
                Series {
                    label: "GPS-only",
                    color: plot::GPS,
                    points: &gps,
                },
                Series {
                    label: "fused",
                    color: plot::FUSED,
                    points: &fused,
                },
            ],
            &[Series {
                label: "tower fixes",
                color: plot::FIX,
                points: &fixes,
            }],
            &self.towers(),
        )?;
        written.push(path);

        let column = |e: &Errors, k: usize| -> Vec<(f64, f64)> {
            e.series.iter().map(|s| (s[0], s[k])).collect()
        };
        // Time since the flight's start reads better than Unix seconds.
        let t0 = self.truth.first().map_or(0.0, |s| s.t);
        let since = |v: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
            v.into_iter().map(|(t, y)| (t - t0, y)).collect()
        };
        let axes: Vec<[Vec<(f64, f64)>; 2]> = (1..=4)
            .map(|k| {
                [
                    since(column(&errors.gps_only, k)),
                    since(column(&errors.fused, k)),
                ]
            })
            .collect();
        let panel = |label: &'static str, k: usize| Panel {
            y_label: label,
            series: vec![
                Series {
                    label: "GPS-only",
                    color: plot::GPS,
                    points: &axes[k][0],
                },
                Series {
                    label: "fused",
                    color: plot::FUSED,
                    points: &axes[k][1],
                },
            ],
        };
        let path = dir.join("position_error.png");
        plot::time_series(
            &path,
            "Position error over time (estimate minus ground truth)",
            &[
                panel("x error, m", 0),
                panel("y error, m", 1),
                panel("z error, m", 2),
            ],
        )?;
        written.push(path);

        let path = dir.join("heading_error.png");
        plot::time_series(
            &path,
            "Heading error over time (compass-only vs fused)",
            &[Panel {
                y_label: "heading error, deg",
                series: vec![
                    Series {
                        label: "compass (GPS-only filter)",
                        color: plot::GPS,
                        points: &axes[3][0],
                    },
                    Series {
                        label: "fused",
                        color: plot::FUSED,
                        points: &axes[3][1],
                    },
                ],
            }],
        )?;
        written.push(path);

        let path = dir.join("relative_errors.png");
        fn samples(e: &Errors) -> Vec<&[f64]> {
            e.relative.iter().map(|r| &r.trans_samples[..]).collect()
        }
        plot::box_plots(
            &path,
            "Relative translation error per sub-trajectory length (rpg)",
            "sub-trajectory length, m",
            "translation error, m",
            &errors
                .relative_lengths_m
                .iter()
                .map(|d| format!("{d:.1}"))
                .collect::<Vec<_>>(),
            &[
                Boxes {
                    label: "GPS-only",
                    color: plot::GPS,
                    samples: samples(&errors.gps_only),
                },
                Boxes {
                    label: "fused",
                    color: plot::FUSED,
                    samples: samples(&errors.fused),
                },
            ],
        )?;
        written.push(path);
        Ok(written)
    }
}
