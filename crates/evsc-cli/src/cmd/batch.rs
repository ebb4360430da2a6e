//! `evsc batch`: a list of run specifications, in parallel (`docs/python.md`: the same runs as
//! the Python package's `evsc.dist.run`).

use super::{new_run_dir, progress_bar};
use anyhow::Result;
use evsc_campaign::batch::{parse_specs, run_all, Record};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(clap::Args)]
pub struct Args {
    /// Run specifications: one JSON object per line, or a JSON array, each
    /// `{"scenario", "controller", "mu", "speed", "params", "overrides", "seed", "id"}` (only
    /// `scenario` is needed; `docs/python.md`).
    specs: PathBuf,
    /// Threads (0: one per core; at most 256).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Parent directory of the batch folder (a new `batch-<name>-NNN` every time).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
}

static CANCEL: AtomicBool = AtomicBool::new(false);

pub fn run(a: Args) -> Result<()> {
    let text = evsc_config::read_text(&a.specs)?;
    let specs = parse_specs(&text, &a.specs.display().to_string())?;
    anyhow::ensure!(!specs.is_empty(), "{} holds no run specification", a.specs.display());
    // First Ctrl-C: the runs under way stop, the finished ones are written; a second one quits.
    let _ = ctrlc::set_handler(|| {
        if CANCEL.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupted again: stopping now");
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: stopping the runs under way, then writing the finished ones");
    });
    let (threads, capped) = evsc_campaign::batch::thread_count(a.threads);
    if let Some(w) = capped {
        eprintln!("warning: {w}");
    }
    let bar = progress_bar(specs.len() as u64, "batch");
    let start = std::time::Instant::now();
    let records = run_all(&specs, threads, &|n| bar.set_position(n as u64), &CANCEL);
    let elapsed = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let interrupted = CANCEL.load(Ordering::SeqCst);
    let kept: Vec<&Record> =
        records.iter().filter(|r| !(interrupted && r.error.as_deref() == Some("cancelled"))).collect();

    let stem = a.specs.file_stem().map_or("runs".into(), |s| s.to_string_lossy().to_string());
    let run_dir = new_run_dir(&a.out, &format!("batch-{}", evsc_campaign::slug(&stem)))?;
    let mut lines = Vec::new();
    for r in &kept {
        serde_json::to_writer(&mut lines, r)?;
        lines.write_all(b"\n")?;
    }
    evsc_report::atomic::write(&run_dir.path().join("results.jsonl"), &lines)?;
    let dir = run_dir.finish()?;
    let failed: Vec<&&Record> = kept.iter().filter(|r| r.error.is_some()).collect();
    println!(
        "{} runs in {elapsed:.1} s ({:.1} runs/s), {} with an error; wrote {}",
        kept.len(),
        kept.len() as f64 / elapsed.max(1e-9),
        failed.len(),
        dir.join("results.jsonl").display()
    );
    if interrupted {
        eprintln!("interrupted: {} holds the {} runs that finished", dir.display(), kept.len());
        std::process::exit(130);
    }
    if !failed.is_empty() {
        for r in failed.iter().take(5) {
            eprintln!("failed: {}: {}", r.id, r.error.as_deref().unwrap_or(""));
        }
        anyhow::bail!(
            "{} of {} runs failed (the first listed above; each with its `error` in {})",
            failed.len(),
            kept.len(),
            dir.join("results.jsonl").display()
        );
    }
    Ok(())
}
