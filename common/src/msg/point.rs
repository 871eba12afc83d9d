use iceoryx2::prelude::ZeroCopySend;

/// Largest cloud a cloud topic carries unless launch.toml gives the topic its own
/// `capacity`: an Ouster OS0-128 in 2048x10 mode. Publishers allocate statically for
/// this many points; a larger cloud is refused.
pub const CLOUD_CAPACITY: usize = 2048 * 128;

/// One LiDAR return, in the frame named by the cloud's header.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pylonloc::PointXYZI")]
#[repr(C)]
pub struct PointXYZI {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub intensity: f32,
}

impl PointXYZI {
    pub const fn new(x: f32, y: f32, z: f32, intensity: f32) -> Self {
        Self { x, y, z, intensity }
    }

    pub fn xyz(&self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }

    /// NaN or infinite coordinates mark missing returns in organised clouds.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}
