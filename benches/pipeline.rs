//! `cargo bench --bench pipeline`: the same code as `pylonloc bench` (transport,
//! stages, end to end), report in `target/bench/report/` (`bench.md`, `bench.json`,
//! PNG plots). `PYLONLOC_BENCH_QUICK=1` for the short run.

use std::process::Command;

fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let built = Command::new(cargo)
        .args(["build", "--release", "--workspace", "--bins"])
        .current_dir(root)
        .status()
        .expect("cargo build");
    assert!(built.success(), "building the stages failed");
    let mut bench = Command::new(format!("{root}/target/release/pylonloc"));
    bench
        .args(["bench", "--out"])
        .arg(format!("{root}/target/bench/report"))
        .current_dir(root);
    if std::env::var_os("PYLONLOC_BENCH_QUICK").is_some() {
        bench.arg("--quick");
    }
    let status = bench.status().expect("pylonloc bench");
    assert!(status.success(), "pylonloc bench failed");
}
