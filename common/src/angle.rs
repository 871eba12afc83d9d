//! Angles.

use core::f64::consts::{PI, TAU};

/// An angle wrapped into (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}
