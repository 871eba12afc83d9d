//! Surveyed pylon lists as power-line operators hand them out (CTU's AERIAL-CORE
//! `gps/V*ISPD.txt`): one pylon per line, `name lat lon alt [description]`, WGS84
//! degrees and metres, tab or space separated.

use std::path::Path;

use crate::io::FileError;

#[derive(Debug, Clone, PartialEq)]
pub struct Pylon {
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

pub fn read(path: &Path) -> Result<Vec<Pylon>, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::new(path, e))?;
    let mut pylons = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut fields = line.split_whitespace();
        let Some(name) = fields.next() else {
            continue;
        };
        if name.starts_with('#') {
            continue;
        }
        let mut number = |what: &str, range: f64| {
            let raw = fields.next().unwrap_or("");
            raw.parse::<f64>()
                .ok()
                .filter(|v| v.abs() <= range)
                .ok_or_else(|| {
                    FileError::new(
                        path,
                        format!(
                            "line {}: {what} `{raw}` is not a number within ±{range}",
                            n + 1
                        ),
                    )
                })
        };
        pylons.push(Pylon {
            name: name.to_owned(),
            lat_deg: number("latitude", 90.0)?,
            lon_deg: number("longitude", 180.0)?,
            alt_m: number("altitude", 10_000.0)?,
        });
    }
    if pylons.is_empty() {
        return Err(FileError::new(path, "no pylons"));
    }
    Ok(pylons)
}
