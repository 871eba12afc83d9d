//! A recorded log as the pipeline's inputs: the messages of the configured topics,
//! decoded into scans, flight-controller odometry and GPS, in file order. A reader
//! thread decodes ahead (decompression and PointCloud2 decoding overlap with the
//! pipeline), bounded so a long log is never held in memory.
//!
//! A log that pylonloc recorded also has every message's exact form beside its ROS
//! form (`io::log::native`): then a message comes with the header it had in the live run,
//! and odometry as it was, not as ROS conventions round it.

use std::collections::HashMap;
use std::path::Path;
use std::sync::mpsc::{sync_channel, Receiver};
use std::thread::JoinHandle;

use super::native::{self, NativePayload, NativeRecord};
use super::{self as log, LogError, LogMessage};
use crate::geo::LocalFrame;
use crate::msg::{Header, Odometry, OdometrySource, PointXYZI};
use crate::ros::convert;
use crate::ros::msgs::{self, NavSatFix, Odometry as RosOdometry, PointCloud2};
use crate::ros::pointcloud2::{decode_points, CloudShape};
use crate::ros::Encoding;

/// Which recorded topic is which input; an empty name is not replayed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayTopics {
    /// sensor_msgs/PointCloud2: the LiDAR scans.
    pub cloud: String,
    /// nav_msgs/Odometry: the flight controller's pose (attitude, heading, velocity).
    pub odometry: String,
    /// nav_msgs/Odometry in the local frame: GPS positions.
    pub gps_odometry: String,
    /// sensor_msgs/NavSatFix: GPS fixes, turned into the local frame of the origin.
    pub navsat: String,
}

/// A message's header as the recording pipeline had it (from the native form).
#[derive(Debug, Clone, Copy)]
pub struct Recorded {
    /// The recording pipeline's epoch.
    pub epoch_ns: u64,
    pub header: Header,
}

impl Recorded {
    fn of(r: &NativeRecord) -> Box<Self> {
        Box::new(Self {
            epoch_ns: r.epoch_ns,
            header: r.header,
        })
    }
}

#[derive(Debug)]
pub enum Replayed {
    Scan {
        stamp_ns: u64,
        frame_id: String,
        points: Vec<PointXYZI>,
        shape: CloudShape,
        native: Option<Box<Recorded>>,
    },
    Fcu {
        stamp_ns: u64,
        odometry: Odometry,
        native: Option<Box<Recorded>>,
    },
    Gps {
        stamp_ns: u64,
        odometry: Odometry,
        native: Option<Box<Recorded>>,
    },
}

#[derive(Debug)]
pub struct ReplayItem {
    pub log_time_ns: u64,
    pub message: Replayed,
}

/// What the reader thread hands over.
#[derive(Debug)]
pub enum ReplayEvent {
    Item(ReplayItem),
    /// One message could not be used (named with its topic and offset); the replay
    /// goes on with the next.
    Skipped(String),
    /// The end of the log: cleanly, or at a damaged record.
    End(Option<LogError>),
}

pub struct ReplaySource {
    rx: Receiver<ReplayEvent>,
    peeked: Option<ReplayEvent>,
    _reader: JoinHandle<()>,
}

/// Decoded items the reader may run ahead by (clouds of a few MB each).
const AHEAD: usize = 8;

impl ReplaySource {
    /// Opens the log (failing here for a missing or unreadable file) and starts
    /// decoding. `origin` is required when NavSatFix is replayed.
    pub fn open(
        path: &Path,
        topics: ReplayTopics,
        origin: Option<LocalFrame>,
        capacity: usize,
    ) -> Result<Self, LogError> {
        let mut reader = log::open(path)?;
        let (tx, rx) = sync_channel(AHEAD);
        let mut decoder = Decoder {
            topics,
            origin,
            capacity,
            natives: HashMap::new(),
        };
        let handle = std::thread::Builder::new()
            .name("replay-reader".into())
            .spawn(move || {
                for item in reader.by_ref() {
                    let event = match item {
                        Ok(msg) => match decoder.decode(&msg) {
                            Ok(Some(item)) => ReplayEvent::Item(item),
                            Ok(None) => continue,
                            Err(reason) => ReplayEvent::Skipped(format!(
                                "`{}` ({}) at byte {}: {reason}",
                                msg.topic, msg.datatype, msg.offset
                            )),
                        },
                        Err(e) => {
                            let _ = tx.send(ReplayEvent::End(Some(e)));
                            return;
                        }
                    };
                    if tx.send(event).is_err() {
                        return;
                    }
                }
                let _ = tx.send(ReplayEvent::End(None));
            })
            .map_err(|e| LogError {
                file: path.display().to_string(),
                offset: 0,
                reason: format!("starting the reader thread: {e}"),
            })?;
        Ok(Self {
            rx,
            peeked: None,
            _reader: handle,
        })
    }

    /// The next event, waiting for the reader (a log is read as fast as it decodes).
    pub fn next_event(&mut self) -> ReplayEvent {
        self.peeked
            .take()
            .or_else(|| self.rx.recv().ok())
            .unwrap_or(ReplayEvent::End(None))
    }

    /// The log time of the next item, waiting for it; None at the end or before a
    /// skipped message (which `next_event` then reports).
    pub fn peek_time(&mut self) -> Option<u64> {
        if self.peeked.is_none() {
            self.peeked = Some(self.next_event());
        }
        match &self.peeked {
            Some(ReplayEvent::Item(item)) => Some(item.log_time_ns),
            _ => None,
        }
    }
}

struct Decoder {
    topics: ReplayTopics,
    origin: Option<LocalFrame>,
    capacity: usize,
    /// The last native form seen per replayed topic, until its ROS form comes.
    natives: HashMap<String, NativeRecord>,
}

impl Decoder {
    /// A native form for one of the replayed topics is kept for its ROS form, which
    /// the recorder writes right after it.
    fn native(&mut self, msg: &LogMessage) -> Result<bool, String> {
        let Some(of) = msg.topic.strip_suffix(native::TOPIC_SUFFIX) else {
            return Ok(false);
        };
        let t = &self.topics;
        let replayed = [&t.cloud, &t.odometry, &t.gps_odometry];
        if of.is_empty() || !replayed.iter().any(|r| r.as_str() == of) {
            return Ok(false);
        }
        if &*msg.datatype != msgs::UINT8_MULTI_ARRAY {
            return Ok(false);
        }
        let encoding = msg
            .encoding
            .ok_or("its message encoding is neither ros1 nor cdr")?;
        let record = NativeRecord::from_cdr(&msg.data, encoding)
            .map_err(|e| format!("{e}; replayed from its ROS form only"))?;
        self.natives.insert(of.to_owned(), record);
        Ok(true)
    }

    /// The native form of the message on `topic` stamped `stamp_ns`, if the recorder
    /// wrote one.
    fn take_native(&mut self, topic: &str, stamp_ns: u64) -> Option<NativeRecord> {
        self.natives
            .remove(topic)
            .filter(|r| r.header.stamp_ns == stamp_ns)
    }

    fn decode(&mut self, msg: &LogMessage) -> Result<Option<ReplayItem>, String> {
        if self.native(msg)? {
            return Ok(None);
        }
        let topic = &*msg.topic;
        let role = |name: &str| !name.is_empty() && name == topic;
        let want = |expected: &str| -> Result<Encoding, String> {
            if &*msg.datatype != expected {
                return Err(format!("is {}, not {expected}", msg.datatype));
            }
            msg.encoding
                .ok_or_else(|| "its message encoding is neither ros1 nor cdr".to_string())
        };
        let message = if role(&self.topics.cloud) {
            let cloud = PointCloud2::decode(&msg.data, want(msgs::POINT_CLOUD2)?)
                .map_err(|e| e.to_string())?;
            let mut points = Vec::new();
            let shape =
                decode_points(&cloud, self.capacity, &mut points).map_err(|e| e.to_string())?;
            let native = self
                .take_native(topic, cloud.header.stamp_ns)
                .filter(|r| {
                    r.payload
                        == NativePayload::Cloud {
                            points: points.len() as u32,
                        }
                })
                .map(|r| Recorded::of(&r));
            Replayed::Scan {
                stamp_ns: cloud.header.stamp_ns,
                frame_id: cloud.header.frame_id,
                points,
                shape,
                native,
            }
        } else if role(&self.topics.odometry) || role(&self.topics.gps_odometry) {
            let ros =
                RosOdometry::decode(&msg.data, want(msgs::ODOMETRY)?).map_err(|e| e.to_string())?;
            let fcu = role(&self.topics.odometry);
            let source = if fcu {
                OdometrySource::FlightController
            } else {
                OdometrySource::Gps
            };
            let stamp_ns = ros.header.stamp_ns;
            let (odometry, native) = match self.take_native(topic, stamp_ns) {
                Some(
                    r @ NativeRecord {
                        payload: NativePayload::Odometry(o),
                        ..
                    },
                ) => (o, Some(Recorded::of(&r))),
                _ => (
                    convert::odometry(&ros, source)
                        .ok_or("a non-finite position or an orientation that is no rotation")?,
                    None,
                ),
            };
            if fcu {
                Replayed::Fcu {
                    stamp_ns,
                    odometry,
                    native,
                }
            } else {
                Replayed::Gps {
                    stamp_ns,
                    odometry,
                    native,
                }
            }
        } else if role(&self.topics.navsat) {
            let fix = NavSatFix::decode(&msg.data, want(msgs::NAV_SAT_FIX)?)
                .map_err(|e| e.to_string())?;
            let origin = self
                .origin
                .as_ref()
                .ok_or("no origin to place the fix in")?;
            match convert::gps_fix(&fix, origin) {
                Some(odometry) => Replayed::Gps {
                    stamp_ns: fix.header.stamp_ns,
                    odometry,
                    native: None,
                },
                // No fix is not a damaged message: the receiver said so.
                None => return Ok(None),
            }
        } else {
            return Ok(None);
        };
        Ok(Some(ReplayItem {
            log_time_ns: msg.log_time_ns,
            message,
        }))
    }
}
