//! `gaitcast eval`: train on some recordings, score the phase methods on others, and write the
//! report with the thesis' analyses.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use gaitcast_eval::ReportContext;
use gaitcast_method::PhaseMethod;

use crate::cmd_train::{load_config, load_trials, resolve_recordings};

/// Evaluate the phase methods on held-out recordings.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Training recordings: session folders or folders of sessions (a shell glob works).
    #[arg(long, required = true, num_args = 1.., value_name = "RECORDING")]
    pub train: Vec<PathBuf>,
    /// Test recordings, same forms as --train.
    #[arg(long, required = true, num_args = 1.., value_name = "RECORDING")]
    pub test: Vec<PathBuf>,
    /// Comma-separated methods: cip, cip-polar, bip, enkf, mean, ridge (trains the ridge
    /// regressor too), trees and cip-trees (what runs live; both train the boosted trees too).
    #[arg(
        long,
        default_value = "cip,cip-polar,bip,enkf,mean",
        value_name = "LIST"
    )]
    pub methods: String,
    /// Forecast horizon (ms).
    #[arg(long, default_value_t = 100.0, value_name = "MS")]
    pub horizon_ms: f64,
    /// Print exactly one JSON object on stdout (everything else goes to stderr).
    #[arg(long)]
    pub json: bool,
    /// Write report.md and PNG figures into DIR.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Per-trial standing calibration of the forces (the walking-pipino README allows it:
    /// only the standing period before the first step is read to set each trial's scale).
    #[arg(long)]
    pub calibrate_standing: bool,
    /// Training configuration as JSON (fields of TrainConfig).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Choose the number of bases and their width by held-out reproduction error.
    #[arg(long)]
    pub select_basis: bool,
    /// Use the configuration as given: skip the grouped cross-validation that otherwise
    /// chooses every setting inside the training recordings.
    #[arg(long)]
    pub no_select: bool,
    /// Write per-sample predictions: DIR/<method>/<recording>.csv (layout: docs/method.md).
    #[arg(long, value_name = "DIR")]
    pub predictions: Option<PathBuf>,
    /// Score another tool's predictions (NAME=DIR, DIR holding <recording>.csv per test
    /// recording in the --predictions layout) with the same metric; repeatable.
    #[arg(long, value_name = "NAME=DIR")]
    pub external: Vec<String>,
    /// Number of grouped folds of the inner cross-validation.
    #[arg(long, default_value_t = 4, value_name = "K")]
    pub folds: usize,
    /// Also evaluate the online adaptation mode: its setting is chosen by grouped
    /// cross-validation inside the training recordings, then on every test recording the
    /// prior adapts on the first --adapt-steps steps and the rest is scored, for the adapted
    /// and the plain `cip` on the same samples (JSON `"adaptation"`).
    #[arg(long)]
    pub adapt: bool,
    /// Steps of each test recording the adaptation may learn from (not scored).
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub adapt_steps: usize,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            train: Vec::new(),
            test: Vec::new(),
            methods: "cip,cip-polar,bip,enkf,mean".into(),
            horizon_ms: 100.0,
            json: false,
            report: None,
            calibrate_standing: false,
            config: None,
            select_basis: false,
            no_select: false,
            predictions: None,
            external: Vec::new(),
            folds: 4,
            adapt: false,
            adapt_steps: 5,
        }
    }
}

fn parse_methods(list: &str) -> anyhow::Result<Vec<PhaseMethod>> {
    let methods: Vec<PhaseMethod> = list
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.parse::<PhaseMethod>()
                .map_err(|e| anyhow::anyhow!("--methods: {e}"))
        })
        .collect::<anyhow::Result<_>>()?;
    if methods.is_empty() {
        anyhow::bail!("--methods names no method (expected a list like cip,bip,mean)");
    }
    Ok(methods)
}

/// `NAME=DIR` of `--external`.
fn parse_external(arg: &str) -> anyhow::Result<(String, PathBuf)> {
    let (name, dir) = arg
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("--external {arg}: expected NAME=DIR"))?;
    let name = name.trim();
    if name.is_empty() || dir.trim().is_empty() {
        anyhow::bail!("--external {arg}: expected NAME=DIR with a non-empty name and folder");
    }
    if name.parse::<PhaseMethod>().is_ok() {
        anyhow::bail!("--external {arg}: `{name}` is a built-in method name; pick another");
    }
    Ok((name.to_string(), PathBuf::from(dir.trim())))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let methods = parse_methods(&args.methods)?;
    if !(args.horizon_ms >= 0.0 && args.horizon_ms.is_finite()) {
        anyhow::bail!(
            "--horizon-ms must be a number >= 0, got {}",
            args.horizon_ms
        );
    }
    let train_dirs = resolve_recordings(&args.train).context("--train")?;
    let test_dirs = resolve_recordings(&args.test).context("--test")?;
    if let Some(d) = train_dirs.iter().find(|d| test_dirs.contains(d)) {
        anyhow::bail!("{} is in both --train and --test", d.display());
    }
    let (train, train_ids) = load_trials(&train_dirs)?;
    let (test, test_ids) = load_trials(&test_dirs)?;
    let mut cfg = load_config(args.config.as_deref(), args.select_basis, &train)?;
    cfg.standing_calibration = args.calibrate_standing;
    let selection = if args.no_select {
        None
    } else {
        let sel = crate::cmd_train::select_settings(&train, &cfg, args.folds, args.horizon_ms)?;
        cfg = sel.config.clone();
        Some(sel)
    };
    eprintln!(
        "training on {} recordings ({} legs), testing on {} ({} legs)...",
        train_ids.len(),
        train.len(),
        test_ids.len(),
        test.len()
    );
    let externals = args
        .external
        .iter()
        .map(|e| parse_external(e))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut out = gaitcast_eval::run(&train, &test, &methods, args.horizon_ms, &cfg)?;
    out.selection = selection;
    if args.adapt {
        out.adaptation = Some(run_adaptation(&train, &test, &cfg, &args)?);
    }
    if let Some(dir) = &args.predictions {
        let files = gaitcast_eval::predictions::write_predictions(
            dir,
            &out.result.traces,
            &out.result.controlled_names,
        )?;
        eprintln!("predictions: {} files under {}", files.len(), dir.display());
    }
    for (name, dir) in &externals {
        let (mr, pc) = gaitcast_eval::predictions::score_external(
            name,
            dir,
            &test,
            &out.result.controlled_names,
            args.horizon_ms,
            &cfg,
        )
        .with_context(|| format!("--external {name}={}", dir.display()))?;
        out.result.methods.insert(name.clone(), mr);
        out.result.phase.by_method.insert(name.clone(), pc);
    }
    if let Some(dir) = &args.report {
        let ctx = ReportContext {
            command: std::env::args().collect::<Vec<_>>().join(" "),
            train_ids: train_ids.clone(),
            test_ids: test_ids.clone(),
            title: String::new(),
        };
        let files = gaitcast_eval::write_report(&out, dir, &ctx)?;
        eprintln!(
            "report: {}",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if args.json {
        let v = out.to_json()?;
        let mut stdout = std::io::stdout().lock();
        serde_json::to_writer(&mut stdout, &v).context("writing JSON to stdout")?;
        writeln!(stdout).context("writing JSON to stdout")?;
    } else {
        print_table(&out);
    }
    Ok(())
}

fn print_table(out: &gaitcast_eval::EvalOutput) {
    let r = &out.result;
    println!(
        "{:<10} {:>10} {:>12} {:>10} {:>10} {:>10}",
        "method",
        "nrmse_now",
        format!("nrmse_+{}ms", r.horizon_ms),
        "cov_now",
        "r2_now",
        "us/sample"
    );
    for (m, mr) in &r.methods {
        println!(
            "{:<10} {:>10.3} {:>12.3} {:>10.3} {:>10.3} {:>10.2}",
            m, mr.nrmse_now, mr.nrmse_ahead, mr.coverage_2sigma, mr.r2_now, mr.us_per_sample
        );
    }
    let d = &out.decomposition;
    for (m, md) in &d.methods {
        println!(
            "{m}: oracle timing {:.3}, oracle amplitude {:.3}, both {:.3} (on {} steps; as predicted {:.3}: first steps {:.3}, middle {:.3}, last {:.3}); heel-strike phase median abs. deviation {:.2} %, {} of {} strikes > {:.0} % away",
            md.mean.oracle_timing,
            md.mean.oracle_amplitude,
            md.mean.oracle_both,
            d.steps,
            md.mean.as_predicted,
            md.by_position.first,
            md.by_position.middle,
            md.by_position.last,
            md.heel_strike_phase_median_abs_dev_pct,
            md.heel_strikes_far,
            md.heel_strikes,
            100.0 * gaitcast_eval::decompose::FAR_PHASE
        );
    }
    println!(
        "stride floor of the test recordings (each step from the other steps of its trial): {:.3}",
        d.stride_floor_mean
    );
    println!(
        "phase (cip): heel strike {:.1} % +- {:.2} %, push-off {:.1} % +- {:.2} %",
        r.phase.heel_strike_mean_pct,
        r.phase.heel_strike_sd_pct,
        r.phase.push_off_mean_pct,
        r.phase.push_off_sd_pct
    );
}

/// `--adapt`: the adaptation setting by grouped CV inside `train`, then adapted vs plain on
/// `test` (same scored samples), with a summary on stderr. Legs too short for the protocol
/// are counted as skipped; when nothing is scorable the outcome says so (not an error).
fn run_adaptation(
    train: &[gaitcast_method::Trial],
    test: &[gaitcast_method::Trial],
    cfg: &gaitcast_method::TrainConfig,
    args: &Args,
) -> anyhow::Result<gaitcast_eval::Adaptation> {
    use gaitcast_method::adapt::{default_adapt_grid, evaluate_adaptation_mode, AdaptEval};
    let ev = AdaptEval {
        adapt_steps: args.adapt_steps,
        method: PhaseMethod::Cip,
        horizon_ms: args.horizon_ms,
    };
    let t0 = std::time::Instant::now();
    let out = evaluate_adaptation_mode(train, test, cfg, &default_adapt_grid(), args.folds, &ev)
        .context("evaluating the adaptation mode failed")?;
    let sel = &out.selection;
    for r in &sel.rows {
        eprintln!(
            "  adapt {:<48} score {:.4}  cov {:.3}",
            r.setting, r.inner_score, r.inner_coverage
        );
    }
    eprintln!(
        "adaptation selection: {} of {} grouped folds scored ({} held-out legs scored, {} too short for {} steps + 1); chose {}",
        sel.folds_scored,
        sel.folds,
        sel.legs_scored,
        sel.legs_skipped,
        ev.adapt_steps,
        if sel.scorable() {
            sel.chosen.map_or_else(|| "off".to_string(), |c| c.label())
        } else {
            "nothing (not scorable)".to_string()
        }
    );
    match (&out.comparison, &out.not_scorable) {
        (Some(c), _) => eprintln!(
            "adaptation: on {} test legs after their first {} steps ({} legs skipped): plain {} NRMSE {:.3} / {:.3} cov {:.3}, adapted {:.3} / {:.3} cov {:.3} ({:.1} steps used per leg; {:.1} s)",
            c.legs_scored,
            ev.adapt_steps,
            out.legs_skipped.len(),
            ev.method,
            c.plain.nrmse_now,
            c.plain.nrmse_ahead,
            c.plain.coverage_2sigma,
            c.adapted.nrmse_now,
            c.adapted.nrmse_ahead,
            c.adapted.coverage_2sigma,
            c.mean_steps_used,
            t0.elapsed().as_secs_f64()
        ),
        (None, reason) => eprintln!(
            "adaptation: not scorable ({}); {} test legs skipped; {:.1} s",
            reason.as_deref().unwrap_or("no reason given"),
            out.legs_skipped.len(),
            t0.elapsed().as_secs_f64()
        ),
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_lists_parse_and_unknown_names_are_named() {
        let m = parse_methods("cip, mean,bip").expect("valid list");
        assert_eq!(
            m,
            vec![PhaseMethod::Cip, PhaseMethod::Mean, PhaseMethod::Bip]
        );
        let err = parse_methods("cip,kalman")
            .expect_err("unknown")
            .to_string();
        assert!(err.contains("kalman"), "{err}");
        assert!(parse_methods(" , ").is_err());
    }
}
