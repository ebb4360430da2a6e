//! What the CLI's test files share: running the binary and temporary folders that clean up.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn evsc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evsc")).args(args).output().expect("evsc runs")
}

/// A fresh folder under the system's temporary directory, removed when dropped.
pub struct TmpDir(PathBuf);

impl TmpDir {
    pub fn new(prefix: &str, name: &str) -> TmpDir {
        let d = std::env::temp_dir().join(format!("{prefix}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TmpDir(d)
    }
}

impl std::ops::Deref for TmpDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TmpDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
