//! The file readers take paths, as users give them: each input goes through a
//! real file, in /dev/shm where it is only memory.

use std::io::Write;
use std::path::PathBuf;

pub struct Input {
    _dir: tempfile::TempDir,
    pub path: PathBuf,
}

pub fn write(data: &[u8], extension: &str) -> Input {
    let dir = tempfile::Builder::new()
        .prefix("pylonloc-fuzz")
        .tempdir_in("/dev/shm")
        .or_else(|_| tempfile::tempdir())
        .expect("a temporary folder");
    let path = dir.path().join(format!("input.{extension}"));
    std::fs::File::create(&path)
        .and_then(|mut f| f.write_all(data))
        .expect("write the input");
    Input { _dir: dir, path }
}
