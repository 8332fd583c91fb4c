//! `gaitcast train`: a model file from recordings.

use std::path::{Path, PathBuf};

use anyhow::Context;
use gaitcast_method::select::{default_grid, select, SelectConfig, Selection};
use gaitcast_method::{TrainConfig, Trial};
use gaitcast_recording::{Recording, SessionStatus, META_FILE};

use gaitcast::trainer::REGRESSOR_HORIZON_MS;

/// Train a model (versioned JSON: configuration, prior, phase surface) from recordings.
#[derive(clap::Args, Default, Debug)]
pub struct Args {
    /// Where to write the model file (JSON).
    #[arg(long, value_name = "MODEL")]
    pub out: PathBuf,
    /// Training configuration as JSON (fields of TrainConfig; missing fields take defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Choose the number of bases and their width by held-out reproduction error.
    #[arg(long)]
    pub select_basis: bool,
    /// Choose every setting (bases, width, noise, carry-over, aid weight, observed channels)
    /// and the sd calibration by grouped cross-validation inside these recordings.
    #[arg(long)]
    pub select: bool,
    /// Number of grouped folds for --select.
    #[arg(long, default_value_t = 4, value_name = "K")]
    pub folds: usize,
    /// Session folders, or folders of session folders (a shell glob works).
    #[arg(required = true, value_name = "RECORDING")]
    pub recordings: Vec<PathBuf>,
}

/// Expand RECORDING arguments: a session folder (has session.json) or a folder whose
/// sub-folders are sessions (sorted by name).
pub fn resolve_recordings(args: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in args {
        if p.join(META_FILE).is_file() {
            out.push(p.clone());
            continue;
        }
        if !p.is_dir() {
            anyhow::bail!("{}: not found, or not a folder (expected a session folder or a folder of sessions)", p.display());
        }
        let mut subs: Vec<PathBuf> = std::fs::read_dir(p)
            .with_context(|| format!("cannot list {}", p.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|d| d.join(META_FILE).is_file())
            .collect();
        if subs.is_empty() {
            anyhow::bail!(
                "{}: neither a session folder (no {META_FILE}) nor a folder of sessions",
                p.display()
            );
        }
        subs.sort();
        out.extend(subs);
    }
    Ok(out)
}

/// Open recordings and turn every leg into a trial. Returns the trials and the session ids.
pub fn load_trials(dirs: &[PathBuf]) -> anyhow::Result<(Vec<Trial>, Vec<String>)> {
    let mut trials = Vec::new();
    let mut ids = Vec::new();
    for d in dirs {
        let rec =
            Recording::open(d).with_context(|| format!("cannot read recording {}", d.display()))?;
        for w in &rec.warnings {
            eprintln!("warning: {w}");
        }
        if rec.meta.status == SessionStatus::Interrupted {
            eprintln!(
                "warning: {} was interrupted; using its {} recorded samples",
                rec.id(),
                rec.len()
            );
        }
        let t = rec
            .trials()
            .with_context(|| format!("recording {}", d.display()))?;
        if t.is_empty() {
            anyhow::bail!(
                "recording {} has no leg with a `<leg>_shank_sag_gyro_dps` column",
                d.display()
            );
        }
        trials.extend(t);
        ids.push(rec.id().to_string());
    }
    Ok((trials, ids))
}

/// The training configuration: the shipped defaults for these training trials
/// ([`TrainConfig::default_for`]: with the accelerometer channels when every trial has raw
/// IMU axes), or the JSON file's fields over [`TrainConfig::default()`].
pub fn load_config(
    path: Option<&Path>,
    select_basis: bool,
    trials: &[Trial],
) -> anyhow::Result<TrainConfig> {
    let mut cfg = match path {
        None => TrainConfig::default_for(trials),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{}: not a valid training configuration", p.display()))?
        }
    };
    if select_basis {
        cfg.select_basis = true;
    }
    Ok(cfg)
}

/// Grouped cross-validation over the fixed grid (see `gaitcast_method::select`), with its
/// table on stderr. Groups are recordings without their leg suffix (so on walking-pipino's
/// `Young__` recordings, subjects).
pub fn select_settings(
    trials: &[Trial],
    base: &TrainConfig,
    folds: usize,
    horizon_ms: f64,
) -> anyhow::Result<Selection> {
    let sel_cfg = SelectConfig {
        folds,
        horizon_ms,
        ..SelectConfig::default()
    };
    let t0 = std::time::Instant::now();
    let sel = select(trials, base, &default_grid(), &sel_cfg)
        .context("cross-validated selection inside the training recordings failed")?;
    eprintln!(
        "selection: {} grouped folds {:?}; inner score (NRMSE now+ahead)/2 of {}:",
        sel.folds, sel.fold_groups, sel.method
    );
    for r in &sel.rows {
        eprintln!(
            "  {:<22} {:>6}  score {:.4}  now {:.4}  ahead {:.4}  cov {:.3}",
            r.lever,
            r.value,
            r.inner_score,
            r.inner_nrmse_now,
            r.inner_nrmse_ahead,
            r.inner_coverage
        );
    }
    eprintln!(
        "selection: chose {} (inner score {:.4}); sd x {:.3} (inner coverage {:.3} -> {:.3}); {} evaluations in {:.1} s",
        sel.chosen.join(", "),
        sel.inner_score,
        sel.output_sd_scale,
        sel.inner_coverage_before,
        sel.inner_coverage_after,
        sel.evaluations,
        t0.elapsed().as_secs_f64()
    );
    eprintln!(
        "selection: sd scale chosen by the least mean held-out Gaussian NLL on {} folds {:?}:",
        sel.sd_fold_groups.len(),
        sel.sd_fold_groups
    );
    eprintln!("  {}", sd_rows_text(&sel.sd_scale_rows));
    if !sel.blend_rows.is_empty() {
        let rows: Vec<String> = sel
            .blend_rows
            .iter()
            .map(|r| format!("w {} score {:.4}", r.cip_weight, r.inner_score))
            .collect();
        eprintln!(
            "selection: cip weight in cip-trees {} (w = weight of cip: 0 trees alone, 1 cip alone; {})",
            sel.blend_cip_weight,
            rows.join("; ")
        );
        eprintln!(
            "selection: cip-trees sd x {} by the least held-out NLL on the sd folds: {}",
            sel.blend_sd_scale,
            sd_rows_text(&sel.blend_sd_rows)
        );
    }
    Ok(sel)
}

/// The candidates of an sd calibration on one line: `x<scale> nll <mean NLL> cov <coverage>`.
fn sd_rows_text(rows: &[gaitcast_method::select::SdScaleRow]) -> String {
    rows.iter()
        .map(|r| {
            format!(
                "x{} nll {:.4} cov {:.3}",
                r.scale, r.mean_nll, r.inner_coverage
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dirs = resolve_recordings(&args.recordings)?;
    let (trials, ids) = load_trials(&dirs)?;
    let mut cfg = load_config(args.config.as_deref(), args.select_basis, &trials)?;
    let mut chosen = Vec::new();
    if args.select {
        let sel = select_settings(&trials, &cfg, args.folds, REGRESSOR_HORIZON_MS)?;
        chosen = sel.chosen.clone();
        cfg = sel.config;
    }
    let mut model =
        gaitcast_method::regress::train_with_regressors(&trials, &cfg, REGRESSOR_HORIZON_MS)
            .context("training failed")?;
    model.training.cv_selection = chosen;
    let json = model.to_json().context("cannot serialise the model")?;
    let tmp = args.out.with_extension("json.tmp");
    std::fs::write(&tmp, json).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, &args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!(
        "model {} from {} recordings ({} legs, {} steps): observed {:?}, controlled {:?} -> {}",
        model.id(),
        ids.len(),
        trials.len(),
        model.training.n_steps,
        model.observed_names(),
        model.controlled_names(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_session(dir: &Path) {
        std::fs::create_dir_all(dir).expect("mkdir");
        std::fs::write(dir.join(META_FILE), "{}").expect("write");
    }

    #[test]
    fn recording_arguments_expand_folders_of_sessions_and_reject_others() {
        let tmp = tempfile::tempdir().expect("tmp");
        let root = tmp.path().join("recs");
        fake_session(&root.join("b"));
        fake_session(&root.join("a"));
        std::fs::create_dir_all(root.join("not_a_session")).expect("mkdir");
        let got = resolve_recordings(std::slice::from_ref(&root)).expect("folder of sessions");
        assert_eq!(got, vec![root.join("a"), root.join("b")]);
        let got = resolve_recordings(&[root.join("b")]).expect("one session");
        assert_eq!(got, vec![root.join("b")]);
        let err = resolve_recordings(&[root.join("not_a_session")])
            .expect_err("empty folder")
            .to_string();
        assert!(
            err.contains("not_a_session") && err.contains("session.json"),
            "{err}"
        );
        let err = resolve_recordings(&[tmp.path().join("missing")])
            .expect_err("missing")
            .to_string();
        assert!(
            err.contains("missing") && err.contains("not found"),
            "{err}"
        );
    }

    #[test]
    fn a_bad_training_config_names_the_file() {
        let tmp = tempfile::tempdir().expect("tmp");
        let p = tmp.path().join("cfg.json");
        std::fs::write(&p, "{\"ridge\": \"lots\"}").expect("write");
        let err = format!(
            "{:#}",
            load_config(Some(&p), false, &[]).expect_err("bad config")
        );
        assert!(err.contains("cfg.json"), "{err}");
        let cfg = load_config(None, true, &[]).expect("defaults");
        assert!(cfg.select_basis);
    }
}
