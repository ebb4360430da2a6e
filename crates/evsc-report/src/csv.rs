//! A small CSV writer: a header line, then rows of numbers or text. The file is written under a
//! temporary name and appears under its own name only when [`CsvWriter::finish`] succeeds.

use anyhow::{Context, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A cell of a row.
pub enum Cell<'a> {
    Num(f64),
    Text(&'a str),
}

impl From<f64> for Cell<'_> {
    fn from(v: f64) -> Self {
        Cell::Num(v)
    }
}

impl<'a> From<&'a str> for Cell<'a> {
    fn from(v: &'a str) -> Self {
        Cell::Text(v)
    }
}

/// Writes one CSV file; every row must have as many cells as the header. Dropped without
/// [`finish`](CsvWriter::finish), it removes its temporary file and leaves no CSV.
pub struct CsvWriter {
    out: BufWriter<File>,
    path: PathBuf,
    tmp: PathBuf,
    columns: usize,
    finished: bool,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[&str]) -> Result<Self> {
        let tmp = crate::atomic::temp_path(path);
        let file = File::create(&tmp).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = CsvWriter {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
            tmp,
            columns: header.len(),
            finished: false,
        };
        writeln!(w.out, "{}", header.join(","))
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(w)
    }

    pub fn row(&mut self, cells: &[Cell<'_>]) -> Result<()> {
        anyhow::ensure!(
            cells.len() == self.columns,
            "{}: row of {} cells for {} columns",
            self.path.display(),
            cells.len(),
            self.columns
        );
        let mut line = String::with_capacity(16 * cells.len());
        for (i, c) in cells.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            match c {
                // `{}` on f64 is the shortest text that reads back to the same number.
                Cell::Num(v) => line.push_str(&v.to_string()),
                Cell::Text(s) => line.push_str(s),
            }
        }
        writeln!(self.out, "{line}").with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// A row of numbers only.
    pub fn nums(&mut self, values: &[f64]) -> Result<()> {
        let cells: Vec<Cell<'_>> = values.iter().map(|&v| Cell::Num(v)).collect();
        self.row(&cells)
    }

    /// Flushes the rows and moves the file to its name; returns that path.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.out.flush().with_context(|| format!("cannot write {}", self.path.display()))?;
        crate::atomic::commit(&self.tmp, &self.path)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        self.finished = true;
        Ok(self.path.clone())
    }
}

impl Drop for CsvWriter {
    fn drop(&mut self) {
        if !self.finished {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_file_appears_only_when_finished() {
        let d = std::env::temp_dir().join(format!("evsc-csv-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("t.csv");
        let mut w = CsvWriter::create(&p, &["t_s", "name"]).unwrap();
        w.row(&[1.5.into(), "a".into()]).unwrap();
        assert!(!p.exists());
        assert_eq!(w.finish().unwrap(), p);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "t_s,name\n1.5,a\n");
        // Dropped unfinished: neither the CSV nor its temporary is left.
        let q = d.join("u.csv");
        let mut w = CsvWriter::create(&q, &["x"]).unwrap();
        assert!(w.nums(&[1.0, 2.0]).is_err());
        drop(w);
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["t.csv"]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
