//! Atomic file writing: every file is written under a temporary name in its own folder and then
//! renamed over the final name, so a file under its final name is always complete, even when a
//! campaign is interrupted mid-write. A failed write leaves neither a partial file nor the temporary.
//! Only a regular file is ever replaced: anything else under the final name is refused.

use anyhow::{anyhow, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A fresh temporary name beside `path`: `.<stem>.tmp-<pid>-<n>.<ext>` (or `.<name>.tmp-<pid>-<n>`
/// without an extension). The extension is kept because the bitmap encoder picks the image
/// format from it; the leading dot keeps it out of ordinary listings.
pub fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.tmp-{pid}-{n}.{}", ext.to_string_lossy()),
        None => format!(".{stem}.tmp-{pid}-{n}"),
    };
    path.with_file_name(name)
}

/// Writes `bytes` to `path` atomically; returns `path`.
pub fn write(path: &Path, bytes: &[u8]) -> Result<PathBuf> {
    replace_with(path, |tmp| {
        let mut f = File::create(tmp)?;
        f.write_all(bytes)?;
        Ok(())
    })
}

/// Lets `fill` write the file at a temporary path (see [`temp_path`]), then renames it to `path`.
/// On any failure the temporary file is removed and the error names `path`.
pub fn replace_with(path: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<PathBuf> {
    if path.file_name().is_none() {
        return Err(anyhow!("cannot write {}: not a file name", path.display()));
    }
    // Only a regular file (or nothing) is replaced: a FIFO, a device, a socket or a folder named
    // as the output is left as it is.
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if !m.is_file() {
            return Err(anyhow!("cannot write {}: it exists and is not a regular file", path.display()));
        }
    }
    let tmp = temp_path(path);
    let done = fill(&tmp).and_then(|()| commit(&tmp, path));
    match done {
        Ok(()) => Ok(path.to_path_buf()),
        Err(e) => {
            // The temporary may not exist (the folder is missing); nothing more to clean then.
            let _ = std::fs::remove_file(&tmp);
            Err(e.context(format!("cannot write {}", path.display())))
        }
    }
}

/// Flushes the finished temporary to disk, then renames it over `path`.
pub(crate) fn commit(tmp: &Path, path: &Path) -> Result<()> {
    // Without the sync a crash right after the rename could leave an empty file under the final name.
    let f = OpenOptions::new().write(true).open(tmp).context("the temporary file is gone")?;
    f.sync_all().context("cannot flush the temporary file")?;
    drop(f);
    std::fs::rename(tmp, path).context("cannot rename the temporary file")
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Dir(PathBuf);
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    fn dir(tag: &str) -> Dir {
        let d = std::env::temp_dir().join(format!("evsc-atomic-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Dir(d)
    }
    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn write_replaces_the_content_and_leaves_no_temporary() {
        let d = dir("replace");
        let p = d.0.join("summary.json");
        assert_eq!(write(&p, b"first").unwrap(), p);
        assert_eq!(write(&p, b"second, longer").unwrap(), p);
        assert_eq!(std::fs::read(&p).unwrap(), b"second, longer");
        assert_eq!(names(&d.0), ["summary.json"]);
    }

    #[test]
    fn temporary_names_keep_the_extension_and_differ() {
        let a = temp_path(Path::new("/x/run.png"));
        let b = temp_path(Path::new("/x/run.png"));
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("/x")));
        assert_eq!(a.extension().unwrap(), "png");
        assert!(a.file_name().unwrap().to_string_lossy().starts_with(".run.tmp-"));
        let c = temp_path(Path::new("notes"));
        assert!(c.to_string_lossy().starts_with(".notes.tmp-"));
    }

    #[test]
    fn failure_in_a_missing_folder_names_the_path() {
        let d = dir("missing");
        let p = d.0.join("no-such-folder").join("report.html");
        let e = write(&p, b"x").unwrap_err();
        assert!(format!("{e:#}").contains(&p.display().to_string()), "{e:#}");
        assert!(names(&d.0).is_empty());
    }

    #[test]
    fn a_failing_writer_leaves_nothing_behind() {
        let d = dir("failing");
        let p = d.0.join("figure.svg");
        write(&p, b"old").unwrap();
        let e = replace_with(&p, |tmp| {
            std::fs::write(tmp, b"half")?;
            Err(anyhow!("drawing failed"))
        })
        .unwrap_err();
        assert!(format!("{e:#}").contains("figure.svg"));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(names(&d.0), ["figure.svg"]);
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_named_as_the_output_is_refused_and_left_alone() {
        use std::os::unix::fs::FileTypeExt;
        let d = dir("fifo");
        let p = d.0.join("scorecard.json");
        let made = std::process::Command::new("mkfifo").arg(&p).status().expect("mkfifo runs");
        assert!(made.success());
        let e = write(&p, b"{}").unwrap_err();
        assert!(format!("{e:#}").contains("not a regular file"), "{e:#}");
        assert!(std::fs::symlink_metadata(&p).unwrap().file_type().is_fifo(), "still the FIFO");
        assert_eq!(names(&d.0), ["scorecard.json"], "no temporary left");
    }
}
