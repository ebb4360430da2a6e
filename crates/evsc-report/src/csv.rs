//! A small CSV writer: a header line, then rows of numbers or text.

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

/// Writes one CSV file; every row must have as many cells as the header.
pub struct CsvWriter {
    out: BufWriter<File>,
    path: PathBuf,
    columns: usize,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[&str]) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = CsvWriter { out: BufWriter::new(file), path: path.to_path_buf(), columns: header.len() };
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

    pub fn finish(mut self) -> Result<PathBuf> {
        self.out.flush().with_context(|| format!("cannot write {}", self.path.display()))?;
        Ok(self.path)
    }
}
