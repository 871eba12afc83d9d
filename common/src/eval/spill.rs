//! Samples of a long run kept on disk until the end instead of in memory: the eval
//! stage needs the whole trajectory for its alignment and relative errors, and an
//! hour at 100 Hz would otherwise grow its memory by the hour. Rows are fixed-size
//! little-endian f64, so the values read back are exactly the values written.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::tum::Stamped;

pub struct Spill<const N: usize> {
    path: PathBuf,
    file: BufWriter<File>,
}

impl<const N: usize> Spill<N> {
    /// Creates (or truncates) the file.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self {
            path: path.to_owned(),
            file: BufWriter::new(File::create(path)?),
        })
    }

    pub fn push(&mut self, row: [f64; N]) -> std::io::Result<()> {
        for v in row {
            self.file.write_all(&v.to_le_bytes())?;
        }
        Ok(())
    }

    /// Every row in the order pushed; the file is removed.
    pub fn read_all(mut self) -> std::io::Result<Vec<[f64; N]>> {
        self.file.flush()?;
        let mut bytes = Vec::new();
        BufReader::new(File::open(&self.path)?).read_to_end(&mut bytes)?;
        std::fs::remove_file(&self.path)?;
        Ok(bytes
            .chunks_exact(8 * N)
            .map(|row| {
                std::array::from_fn(|i| {
                    f64::from_le_bytes(row[8 * i..8 * i + 8].try_into().expect("8 bytes"))
                })
            })
            .collect())
    }
}

/// A pose as the 7 numbers of a spill row.
pub fn stamped_row(s: &Stamped) -> [f64; 7] {
    [s.t, s.p[0], s.p[1], s.p[2], s.rpy[0], s.rpy[1], s.rpy[2]]
}

pub fn row_stamped(r: &[f64]) -> Stamped {
    Stamped {
        t: r[0],
        p: [r[1], r[2], r[3]],
        rpy: [r[4], r[5], r[6]],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_come_back_exactly_and_the_file_goes() {
        let path = std::env::temp_dir().join(format!("pyl-spill-{}.bin", std::process::id()));
        let mut spill = Spill::<3>::create(&path).unwrap();
        let rows: Vec<[f64; 3]> = (0..1000)
            .map(|i| [i as f64 * 0.1, f64::NAN, -1.0 / (i as f64 + 3.0)])
            .collect();
        for r in &rows {
            spill.push(*r).unwrap();
        }
        let back = spill.read_all().unwrap();
        assert!(!path.exists());
        let bits = |v: &[[f64; 3]]| {
            v.iter()
                .flat_map(|r| r.map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&back), bits(&rows));
    }
}
