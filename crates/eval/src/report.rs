//! The Markdown report (`report.md`) and its PNG figures.
#![allow(
    clippy::let_underscore_must_use,
    reason = "writeln! into a String (fmt::Write for String cannot fail)"
)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gaitcast_method::metrics::ChannelScore;

use crate::error::EvalError;
use crate::plots;
use crate::EvalOutput;

/// What the report says about how it was made.
#[derive(Debug, Clone, Default)]
pub struct ReportContext {
    /// The command line, as run.
    pub command: String,
    pub train_ids: Vec<String>,
    pub test_ids: Vec<String>,
    pub title: String,
}

fn f(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "n/a".to_string()
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1} %", 100.0 * v)
    } else {
        "n/a".into()
    }
}

fn ids_line(ids: &[String]) -> String {
    if ids.len() <= 12 {
        ids.join(", ")
    } else {
        format!(
            "{}, ... {} (of {})",
            ids[..6].join(", "),
            ids[ids.len() - 3..].join(", "),
            ids.len()
        )
    }
}

fn channel_row(out: &mut String, method: &str, ch: &str, now: &ChannelScore, ahead: &ChannelScore) {
    let _ = writeln!(
        out,
        "| {method} | {ch} | {} | {} | {} | {} | {} | {} | {} | {} |",
        f(now.rmse, 3),
        f(now.nrmse, 3),
        f(now.mape_stance_pct, 1),
        f(now.r2, 3),
        pct(now.coverage_2sigma),
        f(ahead.rmse, 3),
        f(ahead.nrmse, 3),
        pct(ahead.coverage_2sigma),
    );
}

/// The report's Markdown text (figures referenced by file name).
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn markdown(out: &EvalOutput, ctx: &ReportContext, figures: &[(String, String)]) -> String {
    let r = &out.result;
    let mut s = String::new();
    let title = if ctx.title.is_empty() {
        "gaitcast evaluation report"
    } else {
        ctx.title.as_str()
    };
    let _ = writeln!(s, "# {title}\n");
    if !ctx.command.is_empty() {
        let _ = writeln!(s, "Command:\n\n```\n{}\n```\n", ctx.command);
    }
    let _ = writeln!(
        s,
        "- training recordings ({}): {}",
        ctx.train_ids.len(),
        ids_line(&ctx.train_ids)
    );
    let _ = writeln!(
        s,
        "- test recordings ({}): {}",
        ctx.test_ids.len(),
        ids_line(&ctx.test_ids)
    );
    let _ = writeln!(
        s,
        "- trials (legs): {} train, {} test; training steps: {}",
        r.train_trials, r.test_trials, r.train_steps
    );
    let _ = writeln!(
        s,
        "- controlled channels: {}; model id `{}`",
        r.controlled_names.join(", "),
        r.model_id
    );
    let _ = writeln!(s, "- forecast horizon: {} ms", f(r.horizon_ms, 0));
    let _ = writeln!(
        s,
        "- per-trial standing calibration: **{}**{}\n",
        if r.standing_calibration {
            "used"
        } else {
            "not used"
        },
        if r.standing_calibration {
            " (each trial's forces divided by their median over the standing period before the first movement; nothing after the first step sets the scale)"
        } else {
            ""
        }
    );
    let _ = writeln!(s, "## Metrics\n");
    let _ = writeln!(
        s,
        "Each test trial is scored from its first to its last heel strike (heel force, used for scoring only); \
standing before and after is scored separately. RMSE is in the channel's unit (counts, or standing units when calibrated). \
NRMSE = RMSE / (p99 - p1 of the measured channel over the scored test samples, pooled over the test trials); \
\"per-trial\" normalises each test trial by its own p99 - p1 and averages the trials. MAPE is over stance samples only: \
reference above p1 + 10 % of the p1..p99 range (the stance threshold convention of in-shoe pressure systems); \
near-zero swing samples are excluded. R2 = 1 - SSE/SST. Coverage = fraction of samples whose measurement lies inside \
the estimate's +-2 sd band. \"Now\" is the estimate at the current sample; \"ahead\" is the forecast made at sample t for \
t + horizon, scored against the measurement at t + horizon. us/sample is the wall-clock compute per sample of one leg, \
single thread, as measured during this run.\n"
    );
    let _ = writeln!(s, "## Summary (mean over channels)\n");
    let _ = writeln!(
        s,
        "| method | NRMSE now | NRMSE +{} ms | per-trial NRMSE now / ahead | coverage now | coverage ahead | MAPE stance now | R2 now | us/sample |",
        f(r.horizon_ms, 0)
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for (m, mr) in &r.methods {
        let _ = writeln!(
            s,
            "| {m} | {} | {} | {} / {} | {} | {} | {} % | {} | {} |",
            f(mr.nrmse_now, 3),
            f(mr.nrmse_ahead, 3),
            f(mr.nrmse_now_per_trial, 3),
            f(mr.nrmse_ahead_per_trial, 3),
            pct(mr.coverage_2sigma),
            pct(mr.coverage_2sigma_ahead),
            f(mr.mape_stance_pct_now, 1),
            f(mr.r2_now, 3),
            f(mr.us_per_sample, 2)
        );
    }
    let _ = writeln!(s, "\n## Per channel\n");
    let _ = writeln!(s, "| method | channel | RMSE now | NRMSE now | MAPE stance % | R2 | coverage | RMSE ahead | NRMSE ahead | coverage ahead |");
    let _ = writeln!(
        s,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for (m, mr) in &r.methods {
        for (ch, cr) in &mr.channels {
            channel_row(&mut s, m, ch, &cr.now, &cr.ahead);
        }
    }
    let _ = writeln!(
        s,
        "\n## Standing (before the first and after the last heel strike)\n"
    );
    let _ = writeln!(
        s,
        "NRMSE here uses the walking range of the channel. The phase rate says what the predictor does while the subject \
stands: near 0 cycles/s it holds its phase; near the step rate it believes the subject keeps walking.\n"
    );
    let _ = writeln!(s, "| method | NRMSE before | NRMSE after | phase rate before (cycles/s) | phase rate after | standing scored before / after (s) | no phase yet before |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- |");
    for (m, mr) in &r.methods {
        let sb = out.standing.iter().find(|b| &b.method == m);
        let _ = writeln!(
            s,
            "| {m} | {} | {} | {} | {} | {} / {} | {} |",
            f(mr.nrmse_standing_before, 3),
            f(mr.nrmse_standing_after, 3),
            sb.map_or("n/a".into(), |b| f(b.before_phase_rate_hz, 2)),
            sb.map_or("n/a".into(), |b| f(b.after_phase_rate_hz, 2)),
            sb.map_or("n/a".into(), |b| f(b.before_secs, 1)),
            sb.map_or("n/a".into(), |b| f(b.after_secs, 1)),
            sb.map_or("n/a".into(), |b| pct(b.before_no_phase_frac)),
        );
    }
    let _ = writeln!(s, "\n## Phase coherence (thesis 5.3.2)\n");
    let _ = writeln!(
        s,
        "Estimated phase at each test heel strike (heel force) and at each step's maximum toe force (push-off), circular mean \
and circular SD in % of the cycle. The thesis' Table 5.1 figures are placeholders (see READING-NOTES) and are not compared.\n"
    );
    let _ = writeln!(s, "| method | heel strike mean % | heel strike SD % | max push-off mean % | max push-off SD % | steps |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for (m, pc) in &r.phase.by_method {
        let _ = writeln!(
            s,
            "| {m} | {} | {} | {} | {} | {} |",
            f(pc.heel_strike_mean_pct, 1),
            f(pc.heel_strike_sd_pct, 2),
            f(pc.push_off_mean_pct, 1),
            f(pc.push_off_sd_pct, 2),
            pc.n_steps
        );
    }
    decomposition_section(&mut s, &out.decomposition);
    let a = &out.analyses;
    let _ = writeln!(s, "\n## Basis comparison (thesis 5.4.1, Table 5.2)\n");
    let _ = writeln!(
        s,
        "On the {} training steps (recorded units: deg, deg/s, counts), each DOF's mean step trajectory (steps resampled to \
100 phase points) and every single step are fitted by ridge least squares. MAPE: samples above p1 + 10 % of the range. \
Gap: |fit(phase 1) - fit(phase 0)| / range, the discontinuity at 0/360 degrees. The Gaussian basis is the non-periodic \
one of the reference library intprim, for contrast. The thesis' \"sines\" had a gap (1.96 %, 0.75 %); a Fourier series \
of integer harmonics is periodic and has none by construction.\n",
        a.n_training_steps
    );
    let _ = writeln!(s, "| DOF | basis | weights | mean traj. MSE | mean traj. MAPE % | mean traj. gap % | per-step MSE | per-step MAPE % | per-step gap % |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for b in &a.basis_comparison {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            b.dof,
            b.basis,
            b.n_weights,
            f(b.mean_trajectory.mse, 3),
            f(b.mean_trajectory.mape_pct, 2),
            f(b.mean_trajectory.gap_pct, 2),
            f(b.per_step.mse, 3),
            f(b.per_step.mape_pct, 2),
            f(b.per_step.gap_pct, 2)
        );
    }
    let _ = writeln!(s, "\n## PCA (thesis 5.2.1)\n");
    match (&a.pca, &a.pca_error) {
        (Some(p), _) => {
            let _ = writeln!(
                s,
                "All {} channels of the training trials' walking samples ({} samples), each standardised. The first four \
components explain **{}** of the variance (thesis, on its 2.0 mph treadmill trial with 3 angles, gyro and 4 forces per leg \
for both legs: 82.0 %).\n",
                p.channels.len(),
                p.n_samples,
                pct(p.first_four)
            );
            let _ = writeln!(s, "| component | variance explained | cumulative |");
            let _ = writeln!(s, "| --- | --- | --- |");
            let mut cum = 0.0;
            for (i, e) in p.explained.iter().enumerate() {
                cum += e;
                let _ = writeln!(s, "| {} | {} | {} |", i + 1, pct(*e), pct(cum));
            }
            let _ = writeln!(
                s,
                "\nShare of the first four components' variance carried by each channel:\n"
            );
            let _ = writeln!(s, "| channel | share |");
            let _ = writeln!(s, "| --- | --- |");
            for (c, sh) in p.channels.iter().zip(&p.channel_share_first_four) {
                let _ = writeln!(s, "| {c} | {} |", pct(*sh));
            }
        }
        (None, Some(e)) => {
            let _ = writeln!(s, "PCA not computed: {e}");
        }
        _ => {}
    }
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        for (file, caption) in figures {
            let _ = writeln!(s, "![{caption}]({file})\n\n{caption}\n");
        }
    }
    s
}

/// Write `report.md` and the PNGs into `dir` (created if needed). The figures use the `cip`
/// traces (or the first method's) of the first test trial that has at least three heel
/// strikes. Returns the files written.
pub fn write_report(
    out: &EvalOutput,
    dir: &Path,
    ctx: &ReportContext,
) -> Result<Vec<PathBuf>, EvalError> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let r = &out.result;
    let method = if r.methods.contains_key("cip") {
        "cip".to_string()
    } else {
        r.methods.keys().next().cloned().unwrap_or_default()
    };
    let trace = r
        .traces
        .iter()
        .filter(|t| t.method == method)
        .find(|t| t.heel_strikes.len() >= 3);
    let mut figures = Vec::new();
    let mut written = Vec::new();
    if let Some(tr) = trace {
        let p = dir.join("step.png");
        plots::plot_step(tr, &r.controlled_names, &p)?;
        figures.push(("step.png".to_string(), format!("A test step of {} ({}): measured force, estimate now with its +-2 sd band, and the forecast made {} ms earlier.", tr.trial, method, f(r.horizon_ms, 0))));
        written.push(p);
        let p = dir.join("limit_cycle.png");
        plots::plot_limit_cycle(tr, &p)?;
        figures.push(("limit_cycle.png".to_string(), format!("Limit cycle (shank angle vs sagittal angular velocity) of {} while walking, coloured by the {method} phase.", tr.trial)));
        written.push(p);
        if let Some(model) = r.model.as_ref() {
            let p = dir.join("phase_surface.png");
            plots::plot_phase_surface(model, tr, &p)?;
            figures.push(("phase_surface.png".to_string(), "Phase Projection surface of the trained model (colour = phase, hue wheel), with the test limit cycle in black.".to_string()));
            written.push(p);
        }
    }
    let md = markdown(out, ctx, &figures);
    let p = dir.join("report.md");
    std::fs::write(&p, md).map_err(|source| EvalError::Io {
        path: p.clone(),
        source,
    })?;
    written.push(p);
    Ok(written)
}

/// "Where the error is": each method's NRMSE with the oracles of `decompose`, and the stride
/// floor of the test recordings.
fn decomposition_section(s: &mut String, d: &crate::decompose::ErrorDecomposition) {
    let _ = writeln!(s, "\n## Where the error is (oracle decomposition)\n");
    let _ = writeln!(
        s,
        "On the {} heel-strike-to-heel-strike steps of the {} test trials with at least {} steps ({} shorter trials left out), \
NRMSE of the estimate now (normalised by the pooled p99 - p1 of these samples) as predicted; with the best shift of the \
prediction per step within +-{} ms (oracle timing: a perfect phase); with the least-squares gain and offset per step \
(oracle amplitude: each step's force scale and baseline known); with both. The stride floor predicts each step by the \
mean of the other steps of the same trial, time-normalised between their true heel strikes: it knows the true timing, the \
step's duration and the trial's own typical step, which no IMU-only predictor has.\n",
        d.steps,
        d.trials,
        crate::decompose::MIN_STEPS,
        d.trials_too_short,
        f(d.max_shift_ms, 0)
    );
    let _ = writeln!(
        s,
        "| method | channel | as predicted | oracle timing | oracle amplitude | oracle both |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for (m, md) in &d.methods {
        let rows = md
            .channels
            .iter()
            .map(|(c, o)| (c.as_str(), o))
            .chain(std::iter::once(("mean", &md.mean)));
        for (c, o) in rows {
            let _ = writeln!(
                s,
                "| {m} | {c} | {} | {} | {} | {} |",
                f(o.as_predicted, 3),
                f(o.oracle_timing, 3),
                f(o.oracle_amplitude, 3),
                f(o.oracle_both, 3)
            );
        }
    }
    let _ = writeln!(
        s,
        "\nHeel-strike phase on the same steps: median |phase - circular mean| and the strikes farther than {} % of the cycle \
(the circular SD of the phase coherence table weighs those heavily).\n",
        f(100.0 * crate::decompose::FAR_PHASE, 0)
    );
    let _ = writeln!(
        s,
        "| method | median abs. deviation % | far strikes / strikes |"
    );
    let _ = writeln!(s, "| --- | --- | --- |");
    for (m, md) in &d.methods {
        let _ = writeln!(
            s,
            "| {m} | {} | {} / {} |",
            f(md.heel_strike_phase_median_abs_dev_pct, 2),
            md.heel_strikes_far,
            md.heel_strikes
        );
    }
    let _ = writeln!(
        s,
        "\nAs predicted, by the step's place in its trial (first: from the first heel strike, gait initiation; last: to the \
last heel strike, termination; the prior is learned from steady steps):\n"
    );
    let _ = writeln!(
        s,
        "| method | first | middle | last | steps (first / middle / last) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- |");
    for (m, md) in &d.methods {
        let p = &md.by_position;
        let _ = writeln!(
            s,
            "| {m} | {} | {} | {} | {} / {} / {} |",
            f(p.first, 3),
            f(p.middle, 3),
            f(p.last, 3),
            p.steps[0],
            p.steps[1],
            p.steps[2]
        );
    }
    let floor: Vec<String> = d
        .stride_floor
        .iter()
        .map(|(c, v)| format!("{c} {}", f(*v, 3)))
        .collect();
    let _ = writeln!(
        s,
        "\nStride floor: {}; mean {}.",
        floor.join(", "),
        f(d.stride_floor_mean, 3)
    );
}
