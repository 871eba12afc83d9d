//! An Ouster OS lidar as a source: lidar packets from UDP (or from a pcap file,
//! paced as recorded) are assembled into frames, projected, and published zero-copy
//! as an organised, destaggered cloud (rows = beams, NaN where there is no return),
//! and, when the launch file connects `returns`, every pixel's range, reflectivity,
//! signal, near-IR, ring and column time beside it.

use std::os::fd::RawFd;
use std::process::ExitCode;

use pylonloc_common::msg::{FrameId, MsgKind};
use pylonloc_common::ouster::{
    publisher, Clock, Field, FramePublisher, Intensity, PacketSource, Receiver, SensorInfo,
    SourceParams, Stream,
};
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// The sensor's metadata JSON (as the sensor or ouster-sdk wrote it).
    metadata: String,
    #[serde(flatten)]
    source: SourceParams,
    frame_id: String,
    intensity: Intensity,
    /// Publish frames that lack columns (NaN there) instead of dropping them.
    publish_incomplete: bool,
    clock: Clock,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            metadata: String::new(),
            source: SourceParams::default(),
            frame_id: "os_sensor".into(),
            intensity: Intensity::Reflectivity,
            publish_incomplete: true,
            clock: Clock::Host,
        }
    }
}

struct Ouster {
    receiver: Receiver,
    publisher: FramePublisher,
    all_fields: bool,
}

impl Stage for Ouster {
    type Params = Params;
    /// The flight controller's odometry: each scan carries the pose at its capture.
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("fcu", MsgKind::Odometry)];
    const OUTPUTS: &'static [PortSpec] = publisher::OUTPUTS;

    fn new(params: Params) -> Result<Self, StageError> {
        let info = SensorInfo::from_param("metadata", &params.metadata)?;
        let source = PacketSource::open(&info, &params.source)?;
        Ok(Self {
            // Only what the cloud carries: the range and the chosen intensity.
            receiver: Receiver::new(
                source,
                &info,
                params.metadata.into(),
                &[params.intensity.field()],
            ),
            all_fields: false,
            publisher: FramePublisher::new(
                &info,
                params.intensity,
                params.publish_incomplete,
                params.clock,
                FrameId::new(&params.frame_id),
            ),
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        if let Payload::Odometry(odometry) = input.payload {
            self.publisher.push_pose(input.header.stamp_ns, odometry);
        }
        Ok(())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        // A bench setup or a recording without a flight controller is normal.
        false
    }

    fn device(&self) -> Option<RawFd> {
        Some(self.receiver.fd())
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if out.is_open(publisher::RETURNS) && !self.all_fields {
            // Before the first packet: every frame published has every field.
            self.receiver
                .set_fields(&[Field::Reflectivity, Field::Signal, Field::NearIr]);
            self.all_fields = true;
        }
        let mut published = Ok(());
        let publisher = &mut self.publisher;
        let stream = self.receiver.read(&mut |frame| {
            if let Err(e) = publisher.publish(frame, out) {
                published = Err(e);
            }
        })?;
        if stream == Stream::Ended {
            out.finish();
        }
        published
    }

    fn stop(&mut self) {
        tracing::info!(
            "ouster: {:?}; incomplete frames not published: {}",
            self.receiver.stats(),
            self.publisher.dropped_incomplete()
        );
    }
}

fn main() -> ExitCode {
    run_main::<Ouster>("ouster")
}
