use iceoryx2::prelude::ZeroCopySend;

/// What the sensor measured at one pixel of an organised scan, beside the cloud's
/// x, y, z: the fields of ouster-ros's `PointOS` that the cloud does not carry.
/// A `returns` message is index-aligned with the `scan` of the same seq (same
/// width x height, same destaggered layout), so point `i` of the one is return `i`
/// of the other.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize)]
#[type_name("pylonloc::LidarReturn")]
#[repr(C)]
pub struct LidarReturn {
    /// Range to the return, mm (0: no return).
    pub range_mm: u32,
    /// Capture time of the pixel's column after the header stamp, ns: the sensor's
    /// own column timestamp, so a sweep's real timing (not the nominal one of
    /// `CloudLayout`) is there for deskewing.
    pub t_ns: u32,
    /// Calibrated reflectivity (8 bits on the low-data profiles).
    pub reflectivity: u16,
    /// Signal photons (0 on profiles without signal).
    pub signal: u16,
    /// Near-infrared (ambient) photons.
    pub near_ir: u16,
    /// Beam index, 0 = top row.
    pub ring: u16,
}
