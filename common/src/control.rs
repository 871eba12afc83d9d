//! The launcher's control socket: `pylonloc status` and `pylonloc swap` talk to a
//! running launcher through it, one JSON request and one JSON reply per connection.
//! The bridge stage asks it too, to answer `pylonloc status --remote`.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use crate::msg::StageStats;

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Request {
    Status,
    Swap {
        stage: String,
        exec: Option<String>,
        set: Vec<String>,
    },
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    Status(StatusReport),
    Swapped(SwapReport),
    Error(String),
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StatusReport {
    pub domain: String,
    pub uptime_s: f64,
    pub out_dir: String,
    pub stages: Vec<StageStatus>,
    pub topics: Vec<TopicInfo>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TopicInfo {
    pub name: String,
    pub service: String,
    pub kind: String,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StageStatus {
    pub name: String,
    pub id: u32,
    pub pid: Option<u32>,
    pub state: String,
    pub restarts: u32,
    pub swaps: u32,
    /// Processes the launcher killed because their heartbeat stopped.
    #[serde(default)]
    pub hangs: u32,
    /// Its process's CPUs and scheduling as the kernel has them (`cpus 1 fifo
    /// 10`), empty while it has none.
    #[serde(default)]
    pub placement: String,
    /// The latest report of the running process.
    pub stats: Option<StageStats>,
    /// Counters summed over every process this stage has had (restarts, swaps).
    pub totals: Totals,
}

#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct Totals {
    pub received: u64,
    pub published: u64,
    pub gaps: u64,
    /// A source's late clock periods (see `StageStats::late_ticks`).
    #[serde(default)]
    pub late_ticks: u64,
    pub duplicates: u64,
    pub errors: u64,
    pub deadline_misses: u64,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SwapReport {
    pub stage: String,
    pub old_pid: u32,
    pub new_pid: u32,
    /// Time both processes ran side by side.
    pub overlap_ms: f64,
}

pub fn socket_path(domain: &str) -> PathBuf {
    std::env::temp_dir()
        .join("pylonloc")
        .join(format!("{domain}.sock"))
}

/// A request from a client, with the channel its reply goes to.
pub type Incoming = (Request, mpsc::Sender<Response>);

/// Binds the socket (refusing if a live launcher owns it) and forwards requests.
pub fn serve(
    domain: &str,
    forward: impl Fn(Incoming) + Send + 'static,
) -> std::io::Result<PathBuf> {
    let path = socket_path(domain);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    if UnixStream::connect(&path).is_ok() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::AddrInUse,
            format!(
                "a pipeline is already running in domain `{domain}` ({})",
                path.display()
            ),
        ));
    }
    // Left by a launcher that was killed: nobody answers on it.
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let mut reader = BufReader::new(&stream);
            let mut line = String::new();
            if reader.read_line(&mut line).is_err() {
                continue;
            }
            let response = match serde_json::from_str::<Request>(&line) {
                Ok(request) => {
                    let (tx, rx) = mpsc::channel();
                    forward((request, tx));
                    rx.recv_timeout(Duration::from_secs(60))
                        .unwrap_or_else(|_| Response::Error("the launcher did not answer".into()))
                }
                Err(e) => Response::Error(format!("bad request: {e}")),
            };
            let mut stream = &stream;
            let _ = serde_json::to_writer(&mut stream, &response);
            let _ = stream.write_all(b"\n");
        }
    });
    Ok(path)
}

/// Sends one request to the launcher of `domain` and waits for its reply.
pub fn request(domain: &str, request: &Request) -> Result<Response, String> {
    let path = socket_path(domain);
    let mut stream = UnixStream::connect(&path).map_err(|e| {
        format!(
            "no pipeline running in domain `{domain}` ({}: {e})",
            path.display()
        )
    })?;
    let mut line = serde_json::to_string(request).map_err(|e| e.to_string())?;
    line.push('\n');
    stream
        .write_all(line.as_bytes())
        .map_err(|e| e.to_string())?;
    let mut reply = String::new();
    BufReader::new(&stream)
        .read_line(&mut reply)
        .map_err(|e| e.to_string())?;
    serde_json::from_str(&reply).map_err(|e| format!("bad reply from the launcher: {e}"))
}
