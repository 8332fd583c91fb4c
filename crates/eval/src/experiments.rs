//! The thesis' condition experiments on the emulator, the switching experiment and the
//! speed-transfer experiment. Pure computation: [`run_all`] returns the figures and
//! [`markdown`] renders them; `gaitcast experiments` writes the file.
//!
//! - Conditions (thesis 5.5 level 3.0 mph, 5.6 3.0 mph at 6 % grade, 5.7 stair ascent): one
//!   emulated trial each; the first 70 % of its steps train, the last 30 % test (cut at a heel
//!   strike of the heel channel); every phase method through [`gaitcast_method::evaluate()`].
//! - Switching: a trial level -> incline -> stairs -> level (each stretch its own emulator
//!   run, joined at a left foot contact), scored for the library (switch and blend), a single
//!   model trained on all three conditions' training steps, and an oracle that runs the
//!   library's expert of the true condition.
//! - Transfer: level trials at 1.8, 2.0, 2.2, 2.5 and 3.0 mph; models trained on one speed
//!   (and on the two extremes) are tested on every speed's held-out steps.
#![allow(
    clippy::let_underscore_must_use,
    reason = "writeln! into a String (fmt::Write for String cannot fail)"
)]

use std::collections::BTreeMap;

use gaitcast_gait::GaitCondition;
use gaitcast_method::metrics::{range_p1_p99, score};
use gaitcast_method::model::trial_heel_strikes;
use gaitcast_method::{
    evaluate, train, Estimator, EvalResult, Gaussian, Model, PhaseMethod, StepEstimate,
    TrainConfig, Trial,
};

use crate::emulate::{condition_change_trial, emulated_trial, split_at_heel_strike, Segment};
use crate::EvalError;
use gaitcast_library::selector::{SelectionMode, SelectorConfig};
use gaitcast_library::{LabelledTrial, ModelLibrary};

/// What to run.
#[derive(Debug, Clone)]
pub struct ExperimentConfig {
    /// Length of each condition trial (min); the thesis used 5.
    pub minutes: f64,
    pub seed: u64,
    pub horizon_ms: f64,
    pub methods: Vec<PhaseMethod>,
    pub train: TrainConfig,
    pub selector: SelectorConfig,
    /// Phase method of the experts in the switching experiment.
    pub switch_method: PhaseMethod,
    /// Length of each stretch of the switching trial (s).
    pub switch_segment_secs: f64,
    /// Steps after a change that count as "during" the change.
    pub during_steps: usize,
    pub transfer_speeds_mph: Vec<f64>,
    /// Length of each transfer trial (min).
    pub transfer_minutes: f64,
    /// Skip the transfer experiment.
    pub skip_transfer: bool,
}

impl ExperimentConfig {
    /// The full run: 5-minute trials, every method, 60 s stretches.
    pub fn full(minutes: f64, seed: u64) -> Self {
        ExperimentConfig {
            minutes,
            seed,
            horizon_ms: 100.0,
            methods: PhaseMethod::ALL.to_vec(),
            train: TrainConfig::default(),
            selector: SelectorConfig::default(),
            switch_method: PhaseMethod::Cip,
            switch_segment_secs: 60.0,
            during_steps: 5,
            transfer_speeds_mph: vec![1.8, 2.0, 2.2, 2.5, 3.0],
            transfer_minutes: minutes,
            skip_transfer: false,
        }
    }

    /// A small run for tests: 1-minute trials, cip and mean, 15 s stretches, three speeds,
    /// and a smaller basis ([`quick_train_config`]).
    pub fn quick(seed: u64) -> Self {
        ExperimentConfig {
            minutes: 1.0,
            methods: vec![PhaseMethod::Cip, PhaseMethod::Mean],
            train: quick_train_config(),
            switch_segment_secs: 15.0,
            transfer_speeds_mph: vec![1.8, 2.5, 3.0],
            transfer_minutes: 0.75,
            ..ExperimentConfig::full(1.0, seed)
        }
    }
}

/// The training configuration of `--quick` runs and tests: the default with 8 von Mises
/// bases per DOF instead of the default's, so a debug build stays fast.
pub fn quick_train_config() -> TrainConfig {
    TrainConfig {
        basis: gaitcast_method::basis::Basis::von_mises_auto(8, 1.0),
        ..TrainConfig::default()
    }
}

/// One of the thesis' condition experiments.
#[derive(Debug, Clone)]
pub struct ConditionResult {
    /// "5.5", "5.6", "5.7".
    pub section: String,
    pub label: String,
    pub condition: GaitCondition,
    pub train_steps: usize,
    pub test_steps: usize,
    pub result: EvalResult,
    pub train_trial: Trial,
    pub test_trial: Trial,
}

/// One condition change of the switching trial.
#[derive(Debug, Clone, PartialEq)]
pub struct ChangeResult {
    pub from: String,
    pub to: String,
    /// Sample of the change.
    pub change_sample: usize,
    /// Time from the change to the library's switch to the new condition (s); `None` if it
    /// never switched within the stretch.
    pub secs_to_switch: Option<f64>,
    /// The same in steps (strides) of the new condition: the number of heel strikes (heel
    /// force) from the change up to and including the switch sample, so 1 = switched within
    /// the first step.
    pub steps_to_switch: Option<usize>,
    /// Active-expert changes inside the stretch after the switch (flicker; 0 is right).
    pub flips_after_switch: usize,
    /// Fraction of the stretch's samples on which the active expert was the right one.
    pub correct_fraction: f64,
}

/// Force error of one system during and after the changes.
#[derive(Debug, Clone, PartialEq)]
pub struct SystemErrors {
    pub system: String,
    /// Mean over channels of the NRMSE now over the first `during_steps` steps after each change.
    pub during_nrmse_now: f64,
    pub during_nrmse_ahead: f64,
    /// The rest of each stretch.
    pub after_nrmse_now: f64,
    pub after_nrmse_ahead: f64,
    pub after_coverage_2sigma: f64,
}

/// The switching experiment.
#[derive(Debug, Clone)]
pub struct SwitchResult {
    pub segments: Vec<Segment>,
    pub changes: Vec<ChangeResult>,
    pub systems: Vec<SystemErrors>,
    /// Active condition at the end of the first stretch (acquisition check).
    pub initial_condition: String,
    pub window_samples: usize,
    pub total_samples: usize,
    /// The library the experiment ran (experts trained on the conditions' training steps).
    pub library: ModelLibrary,
    /// How many times the switch-mode library restarted a trailing expert (re-arming).
    pub rearms: u64,
}

/// One cell of the transfer experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferCell {
    pub train_speeds_mph: Vec<f64>,
    pub test_speed_mph: f64,
    /// Distance to the nearest training speed (mph).
    pub distance_mph: f64,
    pub nrmse_now: BTreeMap<String, f64>,
    pub nrmse_ahead: BTreeMap<String, f64>,
}

/// Everything [`run_all`] measured.
#[derive(Debug, Clone)]
pub struct ExperimentsReport {
    pub minutes: f64,
    pub seed: u64,
    pub horizon_ms: f64,
    pub conditions: Vec<ConditionResult>,
    pub switching: SwitchResult,
    pub transfer: Vec<TransferCell>,
    pub transfer_methods: Vec<PhaseMethod>,
    pub switch_method: PhaseMethod,
    pub selector: SelectorConfig,
    pub during_steps: usize,
    pub switch_segment_secs: f64,
}

fn n_steps(trial: &Trial, cfg: &TrainConfig) -> Result<usize, EvalError> {
    Ok(trial_heel_strikes(trial, &cfg.segmentation)?
        .len()
        .saturating_sub(1))
}

/// The three conditions of thesis 5.5-5.7.
pub fn thesis_conditions() -> Vec<(&'static str, &'static str, GaitCondition)> {
    vec![
        ("5.5", "level, 3.0 mph", GaitCondition::level(3.0)),
        (
            "5.6",
            "incline, 3.0 mph at 6 % grade",
            GaitCondition::incline(3.0, 6.0),
        ),
        ("5.7", "stair ascent", GaitCondition::stairs()),
    ]
}

/// Thesis 5.5-5.7 on emulated trials.
pub fn condition_experiments(cfg: &ExperimentConfig) -> Result<Vec<ConditionResult>, EvalError> {
    let mut out = Vec::new();
    for (i, (section, label, cond)) in thesis_conditions().into_iter().enumerate() {
        let trial = emulated_trial(
            &format!("emu-{}", cond.name()),
            cond,
            cfg.minutes,
            cfg.seed.wrapping_add(i as u64),
        )?;
        let (tr, te, _) = split_at_heel_strike(&trial, 0.7, &cfg.train.segmentation)?;
        let result = evaluate(
            std::slice::from_ref(&tr),
            std::slice::from_ref(&te),
            &cfg.methods,
            cfg.horizon_ms,
            &cfg.train,
        )
        .map_err(|source| gaitcast_library::LibraryError::Expert {
            condition: cond.name().into(),
            source,
        })?;
        out.push(ConditionResult {
            section: section.into(),
            label: label.into(),
            condition: cond,
            train_steps: n_steps(&tr, &cfg.train)?,
            test_steps: n_steps(&te, &cfg.train)?,
            result,
            train_trial: tr,
            test_trial: te,
        });
    }
    Ok(out)
}

/// Per-sample outputs of one system over a trial.
struct Run {
    now: Vec<Vec<Gaussian>>,
    ahead: Vec<Vec<Gaussian>>,
}

impl Run {
    fn new(nc: usize, n: usize) -> Self {
        Run {
            now: vec![Vec::with_capacity(n); nc],
            ahead: vec![Vec::with_capacity(n); nc],
        }
    }
    fn push(&mut self, e: &StepEstimate) {
        for (c, (now, ahead)) in self.now.iter_mut().zip(self.ahead.iter_mut()).enumerate() {
            now.push(e.now.get(c).copied().unwrap_or(Gaussian {
                mean: f64::NAN,
                sd: f64::NAN,
            }));
            ahead.push(e.ahead.get(c).copied().unwrap_or(Gaussian {
                mean: f64::NAN,
                sd: f64::NAN,
            }));
        }
    }
}

/// NRMSE (mean over channels) and coverage of `run` on the sample ranges `ranges`, each
/// channel normalised by `norm[c]`; forecasts made at `k` are scored at `k + h` when that is
/// inside the same range.
fn score_ranges(
    trial: &Trial,
    run: &Run,
    ranges: &[(usize, usize)],
    h: usize,
    norm: &[f64],
) -> (f64, f64, f64) {
    let nc = trial.controlled.len();
    let (mut now_sum, mut ahead_sum, mut cov_sum, mut cnt) = (0.0, 0.0, 0.0, 0usize);
    #[allow(
        clippy::needless_range_loop,
        reason = "the index addresses several parallel arrays"
    )]
    for c in 0..nc {
        let meas = &trial.controlled[c].values;
        let (mut m, mut mu, mut sd) = (Vec::new(), Vec::new(), Vec::new());
        let (mut am, mut amu, mut asd) = (Vec::new(), Vec::new(), Vec::new());
        for &(a, b) in ranges {
            for k in a..b.min(meas.len()) {
                let g = run.now[c][k];
                m.push(meas[k]);
                mu.push(g.mean);
                sd.push(g.sd);
                if k + h < b {
                    let g = run.ahead[c][k];
                    am.push(meas[k + h]);
                    amu.push(g.mean);
                    asd.push(g.sd);
                }
            }
        }
        let s_now = score(&m, &mu, &sd, norm[c]);
        let s_ahead = score(&am, &amu, &asd, norm[c]);
        if s_now.nrmse.is_finite() {
            now_sum += s_now.nrmse;
            ahead_sum += s_ahead.nrmse;
            cov_sum += s_now.coverage_2sigma;
            cnt += 1;
        }
    }
    let n = cnt.max(1) as f64;
    if cnt == 0 {
        (f64::NAN, f64::NAN, f64::NAN)
    } else {
        (now_sum / n, ahead_sum / n, cov_sum / n)
    }
}

/// The switching experiment on a level -> incline -> stairs -> level trial. `experts` are the
/// labelled training trials (one or more per condition).
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn switching_experiment(
    cfg: &ExperimentConfig,
    experts: &[LabelledTrial],
) -> Result<SwitchResult, EvalError> {
    let library = ModelLibrary::train(experts, &cfg.train, cfg.selector.clone())?;
    let blend_library = ModelLibrary {
        selector: SelectorConfig {
            mode: SelectionMode::Blend,
            ..cfg.selector.clone()
        },
        ..library.clone()
    };
    let all: Vec<Trial> = experts.iter().map(|t| t.trial.clone()).collect();
    let single: Model =
        train(&all, &cfg.train).map_err(|source| gaitcast_library::LibraryError::Expert {
            condition: "all conditions".into(),
            source,
        })?;
    let secs = cfg.switch_segment_secs;
    let plan = [
        (GaitCondition::level(3.0), secs),
        (GaitCondition::incline(3.0, 6.0), secs),
        (GaitCondition::stairs(), secs),
        (GaitCondition::level(3.0), secs),
    ];
    let (trial, segments) =
        condition_change_trial("emu-switching", &plan, cfg.seed.wrapping_add(1000))?;
    let n = trial.len();
    let nc = trial.controlled.len();
    let mut lib_est = library.estimator(cfg.switch_method, cfg.horizon_ms)?;
    let mut blend_est = blend_library.estimator(cfg.switch_method, cfg.horizon_ms)?;
    let mut single_est = single.estimator(cfg.switch_method, cfg.horizon_ms)?;
    let conds = library
        .conditions()
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>();
    let expert_of = |label: &str| conds.iter().position(|c| c == label);
    let truth: Vec<Option<usize>> = {
        let mut v = vec![None; n];
        for s in &segments {
            let idx = expert_of(&s.condition);
            for x in v.iter_mut().take(s.end).skip(s.start) {
                *x = idx;
            }
        }
        v
    };
    let (mut r_lib, mut r_blend, mut r_single, mut r_oracle) = (
        Run::new(nc, n),
        Run::new(nc, n),
        Run::new(nc, n),
        Run::new(nc, n),
    );
    let mut active = Vec::with_capacity(n);
    let mut obs = vec![0.0; trial.observed.len()];
    #[allow(
        clippy::needless_range_loop,
        reason = "the index addresses several parallel arrays"
    )]
    for k in 0..n {
        for (o, c) in obs.iter_mut().zip(&trial.observed) {
            *o = c.values[k];
        }
        r_lib.push(&lib_est.step(&obs));
        r_blend.push(&blend_est.step(&obs));
        r_single.push(&single_est.step(&obs));
        active.push(lib_est.active_index());
        let oracle = truth[k]
            .and_then(|i| lib_est.expert_estimate(i))
            .cloned()
            .unwrap_or_default();
        r_oracle.push(&oracle);
    }
    let hs = trial_heel_strikes(&trial, &cfg.train.segmentation)?;
    let mut changes = Vec::new();
    let mut during = Vec::new();
    let mut after = Vec::new();
    for w in segments.windows(2) {
        let (prev, seg) = (&w[0], &w[1]);
        let target = expert_of(&seg.condition);
        let switch_at = (seg.start..seg.end).find(|&k| Some(active[k]) == target);
        let flips = switch_at
            .map(|s| {
                (s + 1..seg.end)
                    .filter(|&k| active[k] != active[k - 1])
                    .count()
            })
            .unwrap_or(0);
        let correct = (seg.start..seg.end)
            .filter(|&k| Some(active[k]) == target)
            .count() as f64
            / (seg.end - seg.start).max(1) as f64;
        let in_seg: Vec<usize> = hs
            .iter()
            .copied()
            .filter(|&h| h >= seg.start && h < seg.end)
            .collect();
        changes.push(ChangeResult {
            from: prev.condition.clone(),
            to: seg.condition.clone(),
            change_sample: seg.start,
            secs_to_switch: switch_at.map(|s| (s - seg.start) as f64 / trial.sample_rate_hz),
            steps_to_switch: switch_at.map(|s| in_seg.iter().filter(|&&h| h <= s).count().max(1)),
            flips_after_switch: flips,
            correct_fraction: correct,
        });
        // during: from the change to the heel strike that ends the `during_steps`-th step
        let split = in_seg
            .get(cfg.during_steps)
            .copied()
            .unwrap_or(seg.end)
            .min(seg.end);
        during.push((seg.start, split));
        after.push((split, seg.end));
    }
    let h = (cfg.horizon_ms / 1000.0 * trial.sample_rate_hz).round() as usize;
    let norm: Vec<f64> = trial
        .controlled
        .iter()
        .map(|c| range_p1_p99(&c.values))
        .collect();
    let systems = [
        ("library (switch)", &r_lib),
        ("library (blend)", &r_blend),
        ("single model, all conditions", &r_single),
        ("oracle (true condition's expert)", &r_oracle),
    ]
    .into_iter()
    .map(|(name, run)| {
        let (dn, da, _) = score_ranges(&trial, run, &during, h, &norm);
        let (an, aa, ac) = score_ranges(&trial, run, &after, h, &norm);
        SystemErrors {
            system: name.into(),
            during_nrmse_now: dn,
            during_nrmse_ahead: da,
            after_nrmse_now: an,
            after_nrmse_ahead: aa,
            after_coverage_2sigma: ac,
        }
    })
    .collect();
    let initial_condition = segments
        .first()
        .and_then(|s| active.get(s.end.saturating_sub(1)))
        .and_then(|&i| conds.get(i))
        .cloned()
        .unwrap_or_default();
    Ok(SwitchResult {
        segments,
        changes,
        systems,
        initial_condition,
        window_samples: lib_est.window_samples(),
        total_samples: n,
        library,
        rearms: lib_est.rearms(),
    })
}

/// Speed transfer on level walking.
pub fn transfer_experiment(
    cfg: &ExperimentConfig,
) -> Result<(Vec<TransferCell>, Vec<PhaseMethod>), EvalError> {
    let methods = vec![PhaseMethod::Cip, PhaseMethod::Mean];
    let speeds = &cfg.transfer_speeds_mph;
    let mut splits = Vec::new();
    for (i, &v) in speeds.iter().enumerate() {
        let t = emulated_trial(
            &format!("emu-level-{v:.1}mph"),
            GaitCondition::level(v),
            cfg.transfer_minutes,
            cfg.seed.wrapping_add(100 + i as u64),
        )?;
        let (tr, te, _) = split_at_heel_strike(&t, 0.7, &cfg.train.segmentation)?;
        splits.push((v, tr, te));
    }
    let mut train_sets: Vec<Vec<usize>> = (0..speeds.len()).map(|i| vec![i]).collect();
    if speeds.len() >= 3 {
        train_sets.push(vec![0, speeds.len() - 1]);
    }
    let mut cells = Vec::new();
    for set in train_sets {
        let train_trials: Vec<Trial> = set.iter().map(|&i| splits[i].1.clone()).collect();
        let train_speeds: Vec<f64> = set.iter().map(|&i| splits[i].0).collect();
        for (v, _, te) in &splits {
            let r = evaluate(
                &train_trials,
                std::slice::from_ref(te),
                &methods,
                cfg.horizon_ms,
                &cfg.train,
            )?;
            let distance = train_speeds
                .iter()
                .map(|s| (s - v).abs())
                .fold(f64::INFINITY, f64::min);
            cells.push(TransferCell {
                train_speeds_mph: train_speeds.clone(),
                test_speed_mph: *v,
                distance_mph: (distance * 10.0).round() / 10.0,
                nrmse_now: r
                    .methods
                    .iter()
                    .map(|(k, m)| (k.clone(), m.nrmse_now))
                    .collect(),
                nrmse_ahead: r
                    .methods
                    .iter()
                    .map(|(k, m)| (k.clone(), m.nrmse_ahead))
                    .collect(),
            });
        }
    }
    Ok((cells, methods))
}

/// Runs the three experiments.
pub fn run_all(cfg: &ExperimentConfig) -> Result<ExperimentsReport, EvalError> {
    let conditions = condition_experiments(cfg)?;
    let experts: Vec<LabelledTrial> = conditions
        .iter()
        .map(|c| LabelledTrial {
            condition: c.condition.name().to_string(),
            trial: c.train_trial.clone(),
        })
        .collect();
    let switching = switching_experiment(cfg, &experts)?;
    let (transfer, transfer_methods) = if cfg.skip_transfer {
        (Vec::new(), Vec::new())
    } else {
        transfer_experiment(cfg)?
    };
    Ok(ExperimentsReport {
        minutes: cfg.minutes,
        seed: cfg.seed,
        horizon_ms: cfg.horizon_ms,
        conditions,
        switching,
        transfer,
        transfer_methods,
        switch_method: cfg.switch_method,
        selector: cfg.selector.clone(),
        during_steps: cfg.during_steps,
        switch_segment_secs: cfg.switch_segment_secs,
    })
}

/// Mean of a transfer metric by distance to the nearest training speed: (distance, mean, n).
pub fn transfer_by_distance(cells: &[TransferCell], method: &str) -> Vec<(f64, f64, usize)> {
    let mut by: BTreeMap<i64, (f64, usize)> = BTreeMap::new();
    for c in cells {
        if let Some(v) = c.nrmse_now.get(method).filter(|v| v.is_finite()) {
            let e = by
                .entry((c.distance_mph * 10.0).round() as i64)
                .or_insert((0.0, 0));
            e.0 += v;
            e.1 += 1;
        }
    }
    by.into_iter()
        .map(|(d, (s, n))| (d as f64 / 10.0, s / n as f64, n))
        .collect()
}

fn f3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "n/a".into()
    }
}
fn f1(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "n/a".into()
    }
}
fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1} %", 100.0 * v)
    } else {
        "n/a".into()
    }
}

/// The Markdown report. `command` is the exact command line; `figures` are (caption, relative
/// path) pairs to embed.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn markdown(r: &ExperimentsReport, command: &str, figures: &[(String, String)]) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "# Experiments: walking conditions, the model library, speed transfer\n"
    );
    let _ = writeln!(o, "Generated by:\n\n```\n{command}\n```\n");
    let _ = writeln!(
        o,
        "Seed {}; condition trials {} min each; forecast horizon {} ms; build: {}.\n",
        r.seed,
        r.minutes,
        r.horizon_ms,
        if cfg!(debug_assertions) {
            "debug (us/sample figures are not representative)"
        } else {
            "release; us/sample is the wall-clock compute per sample of one leg on whatever else the machine was running, so compare it within a table"
        }
    );
    let _ = writeln!(
        o,
        "**All data here is synthetic.** It comes from gaitcast's gait emulator (crates/devices, \
         docs/emulator.md), whose conditions differ in stride time, stance fraction, tibia angle \
         range and force shape and timing as documented there. The figures say how the method \
         behaves on that emulator; they are not measurements of people and must not be quoted as \
         such. The thesis' own Tables 5.3-5.5 are placeholders (seed/READING-NOTES.md), so there \
         is no measured thesis figure to compare against.\n"
    );
    let _ = writeln!(o, "Metrics (crates/method/src/metrics.rs): NRMSE = RMSE / (p99 - p1 of the measured channel over the scored samples), averaged over the four force channels; MAPE over stance samples only (reference above p1 + 10 % of the range; swing samples near zero are excluded because a percentage of ~0 is undefined); coverage = fraction of samples within +-2 sd. \"Now\" is the estimate at the current sample, \"ahead\" the forecast {} ms ahead scored against the measurement then.\n", r.horizon_ms);
    let _ = writeln!(o, "## Thesis 5.5-5.7: level, incline, stairs\n");
    let _ = writeln!(o, "One emulated trial per condition; the first 70 % of its steps (heel strikes of the heel channel) train the model, the last 30 % test it, as in the thesis. (The thesis' stair experiment trained on several ascents and tested on another; here the stair trial is one continuous emulated ascent split the same way.)\n");
    for c in &r.conditions {
        let _ = writeln!(
            o,
            "### {} {} ({} training steps, {} test steps)\n",
            c.section, c.label, c.train_steps, c.test_steps
        );
        let _ = writeln!(o, "| method | NRMSE now | NRMSE ahead | MAPE stance now | R2 now | coverage now | coverage ahead | us/sample |");
        let _ = writeln!(o, "|---|---|---|---|---|---|---|---|");
        for (name, m) in &c.result.methods {
            let _ = writeln!(
                o,
                "| {name} | {} | {} | {} % | {} | {} | {} | {} |",
                f3(m.nrmse_now),
                f3(m.nrmse_ahead),
                f1(m.mape_stance_pct_now),
                f3(m.r2_now),
                pct(m.coverage_2sigma),
                pct(m.coverage_2sigma_ahead),
                f1(m.us_per_sample)
            );
        }
        let ph = &c.result.phase;
        let _ = writeln!(o, "\nPhase coherence (cip, thesis 5.3.2): heel strike at {} +- {} % of the cycle, push-off (toe peak) at {} +- {} %.\n", f1(ph.heel_strike_mean_pct), f1(ph.heel_strike_sd_pct), f1(ph.push_off_mean_pct), f1(ph.push_off_sd_pct));
    }
    for (cap, path) in figures {
        let _ = writeln!(o, "![{cap}]({path})\n");
    }
    let s = &r.switching;
    let _ = writeln!(o, "## Model library: recognising the condition\n");
    let _ = writeln!(
        o,
        "Experts: one `{}` model per condition, trained on the training steps of the three trials above. The selector scores each expert by the prior predictive log-likelihood of the observed channels (tibia angle and sagittal angular velocity) at the expert's own phase estimate, over the last {:.1} stride ({} samples), tempered to {} independent samples per stride; the active expert changes only when another leads by {} nats for {} strides in a row. The blend mode outputs the moment-matched mixture with the softmax weights.\n",
        r.switch_method, r.selector.window_strides, s.window_samples, r.selector.independent_samples_per_stride, r.selector.switch_margin_nats, r.selector.hold_strides
    );
    let _ = writeln!(o, "Test trial: {} ({} samples), a fresh emulator run per stretch (seed {} + stretch index), joined at a left foot contact. Active condition at the end of the first stretch: **{}**.\n", s.segments.iter().map(|g| g.condition.as_str()).collect::<Vec<_>>().join(" -> "), s.total_samples, r.seed.wrapping_add(1000), s.initial_condition);
    let _ = writeln!(o, "| change | switched after (s) | steps to switch | flicker after switch | time on the right expert |");
    let _ = writeln!(o, "|---|---|---|---|---|");
    for c in &s.changes {
        let _ = writeln!(
            o,
            "| {} -> {} | {} | {} | {} | {} |",
            c.from,
            c.to,
            c.secs_to_switch
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "never".into()),
            c.steps_to_switch
                .map(|v| v.to_string())
                .unwrap_or_else(|| "never".into()),
            c.flips_after_switch,
            pct(c.correct_fraction)
        );
    }
    let _ = writeln!(o, "\nReading the selector: a switch waits until the new condition's samples outweigh the old ones in the {:.1}-stride window by the margin, and then for the {:.1}-stride hold; a shorter window or hold would switch sooner and flicker more (not measured here).", r.selector.window_strides, r.selector.hold_strides);
    let _ = writeln!(o, "\nInactive experts that trailed for {} strides were restarted {} times over the trial (re-arming, crates/library/src/selector.rs).", r.selector.rearm_strides, s.rearms);
    let _ = writeln!(o, "\n\"Steps to switch\" counts the heel strikes (heel force) from the change up to the switch, at least 1: 1 means the library switched within the first step of the new condition.\n");
    let _ = writeln!(o, "Force error during the change (first {} steps after each change) and after it (rest of each {} s stretch); NRMSE normalised by each channel's p1..p99 range over the whole switching trial:\n", r.during_steps, r.switch_segment_secs);
    let _ = writeln!(o, "| system | NRMSE now, during | NRMSE ahead, during | NRMSE now, after | NRMSE ahead, after | coverage now, after |");
    let _ = writeln!(o, "|---|---|---|---|---|---|");
    for e in &s.systems {
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} | {} | {} |",
            e.system,
            f3(e.during_nrmse_now),
            f3(e.during_nrmse_ahead),
            f3(e.after_nrmse_now),
            f3(e.after_nrmse_ahead),
            pct(e.after_coverage_2sigma)
        );
    }
    let find = |p: &str| s.systems.iter().find(|e| e.system.starts_with(p));
    if let (Some(lib), Some(single), Some(oracle)) =
        (find("library (switch)"), find("single"), find("oracle"))
    {
        let _ = writeln!(
            o,
            "\nReading it: after the changes the library's NRMSE now is {} against {} for the single model trained on all conditions (oracle {}); during the first {} steps of a change it is {} against {} (oracle {}).{}",
            f3(lib.after_nrmse_now),
            f3(single.after_nrmse_now),
            f3(oracle.after_nrmse_now),
            r.during_steps,
            f3(lib.during_nrmse_now),
            f3(single.during_nrmse_now),
            f3(oracle.during_nrmse_now),
            if (lib.during_nrmse_now - oracle.during_nrmse_now).abs() < 0.01 {
                " The oracle runs the same experts and is no better than the library during a change, so the extra error during a change is in the new expert's own estimate right after the change (it had been running on a condition it does not model), not in the selector's delay."
            } else {
                ""
            }
        );
    }
    let _ = writeln!(o, "\nThe library file: `{{\"format\": \"gaitcast-model-library\", \"format_version\": 1, \"id\", \"selector\", \"experts\": [{{\"condition\", \"model\"}}]}}`, each `model` a complete `gaitcast-model` file (crates/library/src/library.rs). `gaitcast experiments --library-out FILE` writes the library of this experiment; the server trains one from labelled sessions (grouped by `labels.condition`).");
    if !r.transfer.is_empty() {
        let _ = writeln!(o, "\n## Speed transfer (level walking)\n");
        let speeds: Vec<f64> = {
            let mut v: Vec<f64> = r.transfer.iter().map(|c| c.test_speed_mph).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let _ = writeln!(o, "One emulated level trial per speed ({} min each); a model trained on the training steps (first 70 %) of the listed speed(s) is tested on the held-out steps (last 30 %) of every speed. Cells: cip NRMSE now (mean baseline in brackets).\n", r.transfer.first().map(|_| r.minutes).unwrap_or(0.0));
        let _ = write!(o, "| trained on \\ tested at |");
        for v in &speeds {
            let _ = write!(o, " {v:.1} mph |");
        }
        let _ = writeln!(o);
        let _ = writeln!(o, "|---|{}", "---|".repeat(speeds.len()));
        let mut sets: Vec<Vec<f64>> = Vec::new();
        for c in &r.transfer {
            if !sets.contains(&c.train_speeds_mph) {
                sets.push(c.train_speeds_mph.clone());
            }
        }
        for set in &sets {
            let label = set
                .iter()
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(" + ");
            let _ = write!(o, "| {label} mph |");
            for v in &speeds {
                let cell = r
                    .transfer
                    .iter()
                    .find(|c| &c.train_speeds_mph == set && c.test_speed_mph == *v);
                match cell {
                    Some(c) => {
                        let _ = write!(
                            o,
                            " {} ({}) |",
                            f3(c.nrmse_now.get("cip").copied().unwrap_or(f64::NAN)),
                            f3(c.nrmse_now.get("mean").copied().unwrap_or(f64::NAN))
                        );
                    }
                    None => {
                        let _ = write!(o, " |");
                    }
                }
            }
            let _ = writeln!(o);
        }
        let _ = writeln!(
            o,
            "\nBy distance to the nearest training speed (mean over the cells above):\n"
        );
        let _ = writeln!(
            o,
            "| distance (mph) | cip NRMSE now | mean NRMSE now | cells |"
        );
        let _ = writeln!(o, "|---|---|---|---|");
        let cip = transfer_by_distance(&r.transfer, "cip");
        let mean = transfer_by_distance(&r.transfer, "mean");
        for (d, v, n) in &cip {
            let m = mean
                .iter()
                .find(|x| x.0 == *d)
                .map(|x| x.1)
                .unwrap_or(f64::NAN);
            let _ = writeln!(o, "| {d:.1} | {} | {} | {n} |", f3(*v), f3(m));
        }
    }
    o
}
