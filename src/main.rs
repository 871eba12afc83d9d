//! `pylonloc`: launches the pipeline and inspects it while it runs.

mod bench;
mod echo_cmd;
mod eval_cmd;
mod gen_tower_cmd;
mod launch_cmd;
mod launch_file;
mod model_cmd;
mod pcap_replay;
mod perceive_cmd;
mod preflight;
mod progress;
mod remote_cmd;
mod report;
mod scan_cmd;
mod scan_view;
mod sched;
mod shm;
mod status_cmd;
mod supervisor;
mod swap_cmd;
mod view_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use pylonloc_common::domain::{Domain, DEFAULT_DOMAIN};
use pylonloc_common::perception::model::FromScanParams;

use launch_file::LaunchFile;

// `pylonloc bench` reports the heap allocations per scan of each stage.
#[global_allocator]
static GLOBAL: pylonloc_common::alloc_count::Counting = pylonloc_common::alloc_count::Counting;

#[derive(Parser)]
#[command(
    name = "pylonloc",
    version,
    about = "Tower-relative LiDAR localisation for power-line inspection UAVs"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum ModelCmd {
    /// Area-weighted uniform samples of an STL, OBJ or PLY mesh.
    FromMesh {
        mesh: PathBuf,
        #[arg(long, default_value_t = 1000)]
        points: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// The tower cluster of one or more scans (merged by their VIEWPOINTs), without
    /// ground and clutter, origin at the centre of its base.
    FromScan {
        #[arg(required = true)]
        scans: Vec<PathBuf>,
        /// Rotate the tower's main axis to vertical (scans in a tilted frame).
        #[arg(long)]
        level: bool,
        /// Keep only x0,y0,z0,x1,y1,z1 (world frame) before segmenting.
        #[arg(long, allow_hyphen_values = true)]
        crop: Option<String>,
        /// Keep only the points of this class (labelled .npy files: TS40K's
        /// supports are 15).
        #[arg(long)]
        class: Option<u32>,
        /// Keep the conductors and earth wires hanging from the tower (cut by default).
        #[arg(long)]
        keep_conductors: bool,
        /// Points kept (the map loader thins a model to its own spacing).
        #[arg(long, default_value_t = pylonloc_common::perception::model::FROM_SCAN_POINTS)]
        points: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Extent, point count and rotational symmetry of a model, as JSON.
    Info {
        model: PathBuf,
        /// Only the points of this class (labelled .npy files).
        #[arg(long)]
        class: Option<u32>,
    },
}

#[derive(Subcommand)]
enum Cmd {
    /// Start every stage of a launch file, one process each, until Ctrl-C or SIGTERM.
    Launch {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: PathBuf,
        /// Override a stage parameter: STAGE.KEY=VALUE, typed as in the file.
        #[arg(long = "set", value_name = "STAGE.KEY=VALUE")]
        set: Vec<String>,
        /// Where the run writes its results (default: results/<UTC time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop after this many seconds (overrides pipeline.duration_s).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Replace one stage of a running pipeline without a gap: start the new process,
    /// wait until it has handled a message, then stop the old one.
    Swap {
        stage: String,
        /// Another executable for the stage.
        #[arg(long)]
        exec: Option<PathBuf>,
        /// Override a parameter of the stage: KEY=VALUE.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// Show every stage: pid, state, restarts, rate, latency, gaps and duplicates.
    Status {
        /// Print the raw JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        domain: DomainArg,
        #[command(flatten)]
        remote: remote_cmd::RemoteArg,
    },
    /// Write the simulated scan at one moment of a flight as a PCD file or a PNG picture.
    Scan {
        /// Scenario file.
        #[arg(long, default_value = "scenarios/emi.toml")]
        scenario: PathBuf,
        /// Override a scenario value: KEY.PATH=VALUE (e.g. lidar.columns=1024).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Time of the flight, s.
        #[arg(long)]
        at: f64,
        /// Output file (.pcd, or .png for top and side views).
        #[arg(long)]
        out: PathBuf,
    },
    /// Run filter -> segment -> icp on one point-cloud file (PCD or PLY; the prior
    /// pose from the PCD VIEWPOINT) and print every step as JSON.
    Perceive {
        scan: PathBuf,
        /// Tower map (a map or scenario file).
        #[arg(long, conflicts_with = "model")]
        map: Option<PathBuf>,
        /// A single tower model (PCD, PLY or x y z text) ...
        #[arg(long)]
        model: Option<PathBuf>,
        /// ... placed at X,Y,YAW_DEG in the scan's world frame.
        #[arg(long, requires = "model")]
        tower: Option<String>,
        /// A parameter: filter.KEY=VALUE, segment.KEY=VALUE or icp.KEY=VALUE.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Absolute (aligned) and relative errors of a TUM trajectory against a
    /// reference, as JSON (evo's SE(3) alignment or rpg's position-and-yaw).
    Eval {
        /// Reference (ground truth) TUM file.
        reference: PathBuf,
        /// Estimate TUM file.
        estimate: PathBuf,
        #[arg(long, default_value = "se3")]
        align: String,
        /// Largest stamp difference of an associated pair, s.
        #[arg(long, default_value_t = 0.02)]
        max_diff: f64,
        /// Path lengths of evo's relative pose error (consecutive pairs along
        /// the estimate's path), m. rpg's relative errors at 10-50 % of the
        /// reference's length are always computed.
        #[arg(long, value_delimiter = ',', default_value = "10")]
        delta: Vec<f64>,
    },
    /// Make tower models and describe them.
    Model {
        #[command(subcommand)]
        cmd: ModelCmd,
    },
    /// Write pylonloc's procedural lattice tower model.
    GenTower {
        #[arg(long, default_value = "models/lattice_tower.pcd")]
        out: PathBuf,
    },
    /// Latency benchmarks: one hop per message size (iceoryx2 against a Unix socket),
    /// each stage over the number of points, and a real-time flight end to end.
    /// Writes bench.json, bench.md and PNG plots.
    Bench {
        /// A short run of every part on tiny sizes (checks the bench, measures little).
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value = "results/bench")]
        out: PathBuf,
        /// The pipeline of the end-to-end part.
        #[arg(long, default_value = "launch.toml")]
        launch: PathBuf,
        /// Scenario of the stage scans and the icp step's tower map.
        #[arg(long, default_value = "scenarios/emi.toml")]
        scenario: PathBuf,
    },
    /// Send a pcap's UDP payloads to HOST:PORT at their recorded timing (a sensor's
    /// packets to the ouster stage), optionally dropping or swapping some on purpose.
    PcapReplay {
        file: PathBuf,
        #[arg(long)]
        to: String,
        /// Speed-up over the recorded timing.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Only datagrams recorded to this destination port (0: all).
        #[arg(long, default_value_t = 7502)]
        port: u16,
        /// Indices (0-based, of the selected datagrams) not to send.
        #[arg(long, value_delimiter = ',')]
        drop: Vec<u64>,
        /// Indices to send after their successor.
        #[arg(long, value_delimiter = ',')]
        swap: Vec<u64>,
    },
    /// The ground-station page: serves a self-contained page that shows a viz
    /// stage live (top view, errors, rates, stage status) in any browser.
    View {
        /// The viz stage's Foxglove WebSocket.
        #[arg(long, default_value = "ws://127.0.0.1:8765")]
        connect: String,
        /// Where the page is served.
        #[arg(long, default_value = "127.0.0.1:8080")]
        listen: String,
    },
    /// The receiving process of a bench hop (started by `pylonloc bench`).
    #[command(hide = true)]
    BenchPeer {
        kind: String,
        address: String,
        bytes: usize,
        count: usize,
    },
    /// Print the headers of a topic as they arrive.
    Echo {
        /// Topic name from the launch file, or a full service name.
        topic: String,
        /// Stop after this many messages.
        #[arg(long, short = 'n')]
        count: Option<u64>,
        /// Give up after this many seconds without a message.
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
        /// One JSON object per message, with the payload (clouds: the point count).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        domain: DomainArg,
        #[command(flatten)]
        remote: remote_cmd::RemoteArg,
    },
}

/// The `--domain` of the commands that talk to a running pipeline.
#[derive(clap::Args)]
pub(crate) struct DomainArg {
    /// iceoryx2 domain of the pipeline (default: $PYLONLOC_DOMAIN, else the one in ./launch.toml).
    #[arg(long)]
    domain: Option<String>,
}

impl DomainArg {
    pub(crate) fn resolve(&self) -> Result<Domain, String> {
        if let Some(d) = &self.domain {
            return Domain::new(d).map_err(|e| e.to_string());
        }
        let from_file = LaunchFile::load(std::path::Path::new("launch.toml"))
            .map(|f| f.pipeline.domain)
            .unwrap_or_else(|_| DEFAULT_DOMAIN.to_owned());
        Domain::from_env_or(&from_file).map_err(|e| e.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::Launch {
            file,
            set,
            out,
            duration,
        } => launch_cmd::run(&file, &set, out, duration),
        Cmd::Scan {
            scenario,
            set,
            at,
            out,
        } => scan_cmd::scan(&scenario, &set, at, &out).map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::Perceive {
            scan,
            map,
            model,
            tower,
            set,
        } => perceive_cmd::run(perceive_cmd::Args {
            scan: &scan,
            map: map.as_deref(),
            model: model.as_deref(),
            tower: tower.as_deref(),
            set: &set,
        })
        .map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::Eval {
            reference,
            estimate,
            align,
            max_diff,
            delta,
        } => eval_cmd::run(&reference, &estimate, &align, max_diff, &delta).map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::Model { cmd } => match cmd {
            ModelCmd::FromMesh {
                mesh,
                points,
                seed,
                out,
            } => model_cmd::from_mesh(&mesh, points, seed, &out),
            ModelCmd::FromScan {
                scans,
                level,
                crop,
                class,
                keep_conductors,
                points,
                out,
            } => model_cmd::from_scan(
                &scans,
                crop.as_deref(),
                class,
                &FromScanParams {
                    level,
                    points,
                    cut_conductors: !keep_conductors,
                },
                &out,
            ),
            ModelCmd::Info { model, class } => model_cmd::info(&model, class),
        }
        .map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::Bench {
            quick,
            out,
            launch,
            scenario,
        } => bench::run(bench::Settings::new(quick, launch, scenario), &out)
            .map(|()| ExitCode::SUCCESS),
        Cmd::View { connect, listen } => {
            view_cmd::run(&listen, &connect).map(|()| ExitCode::SUCCESS)
        }
        Cmd::PcapReplay {
            file,
            to,
            rate,
            port,
            drop,
            swap,
        } => pcap_replay::run(
            &file,
            &to,
            rate,
            port,
            &pcap_replay::Faults {
                drop: drop.into_iter().collect(),
                swap: swap.into_iter().collect(),
            },
        )
        .map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::BenchPeer {
            kind,
            address,
            bytes,
            count,
        } => bench::peer(&kind, &address, bytes, count).map(|()| ExitCode::SUCCESS),
        Cmd::GenTower { out } => gen_tower_cmd::gen_tower(&out).map(|m| {
            println!("{m}");
            ExitCode::SUCCESS
        }),
        Cmd::Swap {
            stage,
            exec,
            set,
            domain,
        } => swap_cmd::run(&domain, stage, exec, set),
        Cmd::Status {
            json,
            domain,
            remote,
        } => status_cmd::run(&domain, &remote, json),
        Cmd::Echo {
            topic,
            count,
            timeout,
            json,
            domain,
            remote,
        } => match &remote.remote {
            Some(endpoint) => remote_cmd::echo(&remote, endpoint, &topic, count, timeout, json)
                .map(|()| ExitCode::SUCCESS),
            None => echo_cmd::run(&domain, &topic, count, timeout, json),
        },
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("pylonloc: {e}");
            ExitCode::from(2)
        }
    }
}
