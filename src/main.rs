//! `pylonloc`: launches the pipeline and inspects it while it runs.

mod bench;
mod eval_cmd;
mod gen_tower_cmd;
mod launch_file;
mod model_cmd;
use pylonloc_common::perception::model::FromScanParams;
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
mod supervisor;
mod view_cmd;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use pylonloc_common::domain::{Domain, DEFAULT_DOMAIN};
use pylonloc_common::runtime::{stats_topic_name, tool_node, Payload, TopicReader};

use launch_file::LaunchFile;
use pylonloc_common::control::{self, Request, Response};
use supervisor::{log, Supervisor};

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

#[derive(clap::Args)]
struct DomainArg {
    /// iceoryx2 domain of the pipeline (default: $PYLONLOC_DOMAIN, else the one in ./launch.toml).
    #[arg(long)]
    domain: Option<String>,
}

impl DomainArg {
    fn resolve(&self) -> Result<Domain, String> {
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
        } => launch(&file, &set, out, duration),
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
        } => swap(&domain, stage, exec, set),
        Cmd::Status {
            json,
            domain,
            remote,
        } => status(&domain, &remote, json),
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
            None => echo(&domain, &topic, count, timeout, json),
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

fn launch(
    file: &std::path::Path,
    set: &[String],
    out: Option<PathBuf>,
    duration: Option<f64>,
) -> Result<ExitCode, String> {
    let mut launch = LaunchFile::load(file).map_err(|e| e.to_string())?;
    for arg in set {
        launch.apply_override(arg).map_err(|e| e.to_string())?;
    }
    launch.drop_disabled();
    let domain = Domain::from_env_or(&launch.pipeline.domain).map_err(|e| e.to_string())?;
    preflight::check_stages(&launch)?;
    for warning in launch.check_placements().map_err(|e| e.to_string())? {
        log(&format!("warning: {warning}"));
    }
    for s in launch.stages.iter().filter(|s| !s.placement.is_empty()) {
        log(&format!("stage `{}` placed: {}", s.name, s.placement));
    }
    let stats: Vec<String> = launch
        .stages
        .iter()
        .map(|s| stats_topic_name(&launch.pipeline.namespace, &s.name))
        .collect();
    let budget = shm::budget(&launch, &stats);
    let needed: u64 = budget.iter().map(|b| b.bytes).sum();
    for b in budget
        .iter()
        .filter(|b| b.kind != pylonloc_common::msg::MsgKind::StageStats)
    {
        log(&format!(
            "topic {} ({}): up to {:.1} MiB of shared memory",
            b.service,
            b.kind,
            shm::mib(b.bytes)
        ));
    }
    match shm::shm_free_bytes() {
        Some(free) if free < needed => {
            return Err(format!(
                "/dev/shm has {:.1} MiB free but the pipeline needs up to {:.1} MiB; enlarge it (e.g. `mount -o remount,size=...` or docker --shm-size)",
                shm::mib(free),
                shm::mib(needed)
            ))
        }
        Some(free) => log(&format!("shared memory: {:.1} MiB worst case, {:.1} MiB free in /dev/shm", shm::mib(needed), shm::mib(free))),
        None => log(&format!("shared memory: {:.1} MiB worst case (/dev/shm not readable)", shm::mib(needed))),
    }
    let out_dir = out.unwrap_or_else(report::default_out_dir);
    std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    log(&format!(
        "domain `{}`, results in {}",
        domain.name(),
        out_dir.display()
    ));
    // The run's results carry the launch file they came from, overrides listed.
    let mut used = launch.text.clone();
    for arg in set {
        used.push_str(&format!("# --set {arg}\n"));
    }
    std::fs::write(out_dir.join("launch.toml"), used)
        .map_err(|e| format!("{}: {e}", out_dir.display()))?;

    let duration =
        duration.or((launch.pipeline.duration_s > 0.0).then_some(launch.pipeline.duration_s));
    let sources = progress::Sources::of(&launch);
    let supervisor = Supervisor::new(launch, domain.clone(), &budget, out_dir.clone())?;
    let socket =
        control::serve(domain.name(), supervisor.control_sender()).map_err(|e| e.to_string())?;
    let stop = supervisor.stop_sender();
    ctrlc::set_handler(stop).map_err(|e| format!("signal handler: {e}"))?;

    let progress = progress::Progress::start(sources, domain.clone());
    let outcome = supervisor.run(duration.map(Duration::from_secs_f64));
    progress.finish();
    let _ = std::fs::remove_file(&socket);
    pylonloc_common::runtime::remove_stale_resources(&domain);

    report::write(&out_dir, &outcome.status, &budget)
        .map_err(|e| format!("{}: {e}", out_dir.display()))?;
    println!("{}", report::markdown(&outcome.status));
    if let Some(table) = report::accuracy(&out_dir) {
        println!("{table}");
        let _ = std::fs::OpenOptions::new()
            .append(true)
            .open(out_dir.join("report.md"))
            .and_then(|mut f| std::io::Write::write_all(&mut f, table.as_bytes()));
    }
    log(&format!("results in {}", out_dir.display()));
    if outcome.failed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        log(&format!("failed for good: {}", outcome.failed.join(", ")));
        Ok(ExitCode::FAILURE)
    }
}

fn swap(
    domain: &DomainArg,
    stage: String,
    exec: Option<PathBuf>,
    set: Vec<String>,
) -> Result<ExitCode, String> {
    let domain = domain.resolve()?;
    let exec = exec
        .map(|p| std::fs::canonicalize(&p).map_err(|e| format!("--exec {}: {e}", p.display())))
        .transpose()?
        .map(|p| p.display().to_string());
    match control::request(domain.name(), &Request::Swap { stage, exec, set })? {
        Response::Swapped(r) => {
            println!(
                "swapped `{}`: pid {} -> {} ({:.0} ms side by side)",
                r.stage, r.old_pid, r.new_pid, r.overlap_ms
            );
            Ok(ExitCode::SUCCESS)
        }
        Response::Error(e) => Err(e),
        Response::Status(_) => Err("unexpected reply".into()),
    }
}

fn status(
    domain: &DomainArg,
    remote: &remote_cmd::RemoteArg,
    json: bool,
) -> Result<ExitCode, String> {
    let report = match &remote.remote {
        Some(endpoint) => remote_cmd::status(remote, endpoint)?,
        None => match control::request(domain.resolve()?.name(), &Request::Status)? {
            Response::Status(report) => report,
            Response::Error(e) => return Err(e),
            Response::Swapped(_) => return Err("unexpected reply".into()),
        },
    };
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<14} {:>8} {:<10} {:>8} {:>8} {:>8} {:>10} {:>8} {:>8} {:>12} {:>12}  placement",
        "stage",
        "pid",
        "state",
        "restarts",
        "in Hz",
        "out Hz",
        "received",
        "gaps",
        "dups",
        "lat p50 ms",
        "lat p99 ms"
    );
    for s in &report.stages {
        let st = s.stats.unwrap_or_default();
        println!(
            "{:<14} {:>8} {:<10} {:>8} {:>8.1} {:>8.1} {:>10} {:>8} {:>8} {:>12.3} {:>12.3}  {}",
            s.name,
            s.pid.map_or("-".into(), |p| p.to_string()),
            s.state,
            s.restarts,
            st.input_hz,
            st.output_hz,
            s.totals.received,
            s.totals.gaps,
            s.totals.duplicates,
            st.latency_p50_us / 1e3,
            st.latency_p99_us / 1e3,
            if s.placement.is_empty() {
                "-"
            } else {
                &s.placement
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn echo_json(service: &str, h: &pylonloc_common::msg::Header, payload: &Payload<'_>) -> String {
    let value = match payload {
        Payload::Cloud(points) => serde_json::json!({ "points": points.len() }),
        Payload::Returns(returns) => serde_json::json!({
            "returns": returns.len(),
            "with_range": returns.iter().filter(|r| r.range_mm > 0).count(),
        }),
        Payload::Odometry(m) => serde_json::json!(m),
        Payload::Candidates(m) => serde_json::json!({
            "clusters_found": m.clusters_found,
            "candidates": m.as_slice(),
        }),
        Payload::TowerFix(m) => serde_json::json!(m),
        Payload::Estimate(m) => serde_json::json!(m),
        Payload::GroundTruth(m) => serde_json::json!(m),
        Payload::StageStats(m) => serde_json::json!(m),
    };
    serde_json::json!({
        "topic": service,
        "seq": h.seq,
        "stamp_ns": h.stamp_ns,
        "frame_id": h.frame_id,
        "payload": value,
    })
    .to_string()
}

fn echo(
    domain: &DomainArg,
    topic: &str,
    count: Option<u64>,
    timeout: f64,
    json: bool,
) -> Result<ExitCode, String> {
    let domain = domain.resolve()?;
    // Resolve the launch file's topic name through the running launcher, if any.
    let service = match control::request(domain.name(), &Request::Status) {
        Ok(Response::Status(report)) => report
            .topics
            .iter()
            .find(|t| t.name == topic)
            .map_or(topic.to_owned(), |t| t.service.clone()),
        _ => topic.to_owned(),
    };
    let node = tool_node(&domain, "pylonloc-echo").map_err(|e| e.to_string())?;
    let reader =
        TopicReader::open_any(&node, &service).map_err(|e| format!("topic `{service}`: {e}"))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
        .map_err(|e| e.to_string())?;
    let mut seen = 0u64;
    let mut last = std::time::Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && count.is_none_or(|c| seen < c) {
        let got = reader
            .receive(|h, payload| {
                if json {
                    println!("{}", echo_json(&service, h, &payload));
                    return;
                }
                let size = match payload {
                    Payload::Cloud(points) => format!("{} points", points.len()),
                    Payload::Returns(returns) => format!("{} returns", returns.len()),
                    other => other.kind().to_string(),
                };
                let trace: Vec<String> = h
                    .trace
                    .entries()
                    .iter()
                    .map(|e| {
                        format!(
                            "{}:{:.3}ms",
                            e.stage_id,
                            (e.done_ns.saturating_sub(e.received_ns)) as f64 / 1e6
                        )
                    })
                    .collect();
                println!(
                    "{service} seq={} stamp_ns={} frame={} {size} trace=[{}]",
                    h.seq,
                    h.stamp_ns,
                    h.frame_id,
                    trace.join(" ")
                );
            })
            .map_err(|e| e.to_string())?;
        if got.is_some() {
            seen += 1;
            last = std::time::Instant::now();
        } else {
            if last.elapsed().as_secs_f64() > timeout {
                return Err(format!("no message on `{service}` for {timeout} s"));
            }
            reader
                .wait(Duration::from_millis(200))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
