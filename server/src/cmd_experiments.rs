//! `gaitcast experiments`: the thesis' condition experiments (5.5 level 3.0 mph, 5.6 3.0 mph at
//! 6 % grade, 5.7 stair ascent) on emulated trials, the model-library switching experiment
//! against a single model and an oracle, and the speed-transfer experiment; writes
//! docs/experiments.md, optionally with a force figure per condition (crates/library).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use gaitcast_eval::experiments::{markdown, run_all, ExperimentConfig};

/// Reproduce the thesis' experiments on the emulator and the model-library experiments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Markdown file to write.
    #[arg(long, default_value = "docs/experiments.md", value_name = "FILE")]
    pub out: PathBuf,
    /// Length of each condition trial (minutes); the thesis used five.
    #[arg(long, default_value_t = 5.0)]
    pub minutes: f64,
    /// Seed of every emulated trial.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Small and fast: 1-minute trials, cip and mean only, 15 s stretches, three speeds.
    #[arg(long)]
    pub quick: bool,
    /// Forecast horizon (ms).
    #[arg(long, default_value_t = 100.0, value_name = "MS")]
    pub horizon_ms: f64,
    /// Also write a PNG per condition (one test step, cip) into a folder named after --out
    /// (docs/experiments/). About 0.4 MB each, so not committed.
    #[arg(long)]
    pub figures: bool,
    /// Also write the model library of the switching experiment (experts for level,
    /// incline and stairs trained on emulated walking) to FILE, for the live server.
    #[arg(long, value_name = "FILE")]
    pub library_out: Option<PathBuf>,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            out: PathBuf::from("docs/experiments.md"),
            minutes: 5.0,
            seed: 1,
            quick: false,
            horizon_ms: 100.0,
            figures: false,
            library_out: None,
        }
    }
}

/// `docs/experiments.md` -> `docs/experiments/`.
fn figure_dir(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "experiments".into());
    out.with_file_name(stem)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.minutes > 0.0 && args.minutes.is_finite()) {
        anyhow::bail!("--minutes must be > 0, got {}", args.minutes);
    }
    if !(args.horizon_ms >= 0.0 && args.horizon_ms.is_finite()) {
        anyhow::bail!("--horizon-ms must be >= 0, got {}", args.horizon_ms);
    }
    let mut cfg = if args.quick {
        ExperimentConfig::quick(args.seed)
    } else {
        ExperimentConfig::full(args.minutes, args.seed)
    };
    cfg.horizon_ms = args.horizon_ms;
    let t0 = Instant::now();
    eprintln!(
        "experiments: {} min trials, seed {}{}",
        cfg.minutes,
        cfg.seed,
        if args.quick { " (quick)" } else { "" }
    );
    let report = run_all(&cfg).context("running the experiments")?;
    eprintln!("experiments: done in {:.1} s", t0.elapsed().as_secs_f64());
    let mut figures = Vec::new();
    if args.figures {
        let dir = figure_dir(&args.out);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let rel = dir
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        for c in &report.conditions {
            let Some(tr) = c.result.traces.iter().find(|t| t.method == "cip") else {
                continue;
            };
            let name = format!("{}-{}.png", c.section.replace('.', "_"), c.condition.name());
            let path = dir.join(&name);
            gaitcast_eval::plots::plot_step(tr, &c.result.controlled_names, &path)
                .with_context(|| format!("plotting {}", path.display()))?;
            figures.push((
                format!(
                    "{} {}: one test step, cip, measured vs estimate now (+-2 sd) and forecast",
                    c.section, c.label
                ),
                format!("{rel}/{name}"),
            ));
        }
    }
    if let Some(path) = &args.library_out {
        let json = report
            .switching
            .library
            .to_json()
            .context("serialising the model library")?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
        eprintln!(
            "experiments: wrote the model library {} ({}) to {}",
            report.switching.library.id,
            report.switching.library.conditions().join(", "),
            path.display()
        );
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let md = markdown(&report, &command, &figures);
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    std::fs::write(&args.out, md).with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "experiments: wrote {}{}",
        args.out.display(),
        if figures.is_empty() {
            String::new()
        } else {
            format!(" and {} figures", figures.len())
        }
    );
    for c in &report.switching.changes {
        eprintln!(
            "  {} -> {}: switched after {}",
            c.from,
            c.to,
            c.secs_to_switch
                .map(|s| format!("{s:.2} s"))
                .unwrap_or_else(|| "never".into())
        );
    }
    Ok(())
}
