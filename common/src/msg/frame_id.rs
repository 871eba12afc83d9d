use core::fmt;
use iceoryx2::prelude::ZeroCopySend;

/// A ROS-style frame id (`uav1/os_sensor`) in a fixed 32-byte buffer, NUL padded.
#[derive(Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("pylonloc::FrameId")]
#[repr(C)]
pub struct FrameId {
    bytes: [u8; 32],
}

impl FrameId {
    pub const CAPACITY: usize = 32;

    /// Longer names are cut at a character boundary; frame ids are labels, not keys.
    pub fn new(name: &str) -> Self {
        let mut bytes = [0u8; 32];
        let mut end = name.len().min(Self::CAPACITY);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        Self { bytes }
    }

    pub fn as_str(&self) -> &str {
        let len = self
            .bytes
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(Self::CAPACITY);
        core::str::from_utf8(&self.bytes[..len]).unwrap_or("<invalid utf-8>")
    }
}

impl serde::Serialize for FrameId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for FrameId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name: std::borrow::Cow<'de, str> = serde::Deserialize::deserialize(d)?;
        if name.len() > Self::CAPACITY {
            return Err(serde::de::Error::invalid_length(
                name.len(),
                &"a frame id of at most 32 bytes",
            ));
        }
        Ok(Self::new(&name))
    }
}

impl fmt::Debug for FrameId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl fmt::Display for FrameId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_id_round_trips_and_truncates_on_char_boundary() {
        assert_eq!(FrameId::new("uav1/os_sensor").as_str(), "uav1/os_sensor");
        let long = "é".repeat(20); // 40 bytes
        let cut = FrameId::new(&long);
        assert_eq!(cut.as_str(), "é".repeat(16));
    }
}
