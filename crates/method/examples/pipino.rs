//! Dev harness: evaluates every method on the walking-pipino splits of issue 2.
//!
//! `cargo run --release -p gaitcast-method --example pipino -- [within|across|both] [--cal]`
//! Reads ../shared/datasets/walking-pipino/trials/*.csv relative to the repository root
//! (or $PIPINO_DIR); prints one JSON object per split. Examples may do I/O; the library may not.

use std::path::{Path, PathBuf};

use gaitcast_method::{evaluate, with_estimated_angle, Channel, PhaseMethod, TrainConfig, Trial};

fn read_trial(path: &Path) -> Result<Trial, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (ln, line) in lines.enumerate() {
        for (i, f) in line.split(',').enumerate() {
            let v = f.trim().parse::<f64>().map_err(|e| format!("{}: line {} column {}: {e}", path.display(), ln + 2, i + 1))?;
            if let Some(c) = cols.get_mut(i) {
                c.push(v);
            }
        }
    }
    let col = |name: &str| -> Result<Vec<f64>, String> {
        let i = header.iter().position(|h| *h == name).ok_or(format!("{}: no column {name}", path.display()))?;
        Ok(cols[i].clone())
    };
    let imu_raw = ["shank_gyro_x_dps", "shank_gyro_y_dps", "shank_gyro_z_dps", "shank_acc_x_ms2", "shank_acc_y_ms2", "shank_acc_z_ms2"]
        .iter()
        .map(|n| Ok(Channel { name: n.to_string(), values: col(n)? }))
        .collect::<Result<Vec<_>, String>>()?;
    let t = Trial {
        name: path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default(),
        sample_rate_hz: 100.0,
        imu_raw,
        observed: vec![Channel { name: "shank_sag_gyro_dps".into(), values: col("shank_sag_gyro_dps")? }],
        controlled: vec![Channel { name: "toe_counts".into(), values: col("fsr_toe_raw")? }, Channel { name: "heel_counts".into(), values: col("fsr_heel_raw")? }],
        heel_index: Some(1),
    };
    with_estimated_angle(&t).map_err(|e| e.to_string())
}

fn number_after(name: &str, prefix: &str) -> Option<u32> {
    name.strip_prefix(prefix)?.split('_').next()?.parse().ok()
}

pub fn splits(dir: &Path) -> Result<Vec<(&'static str, Vec<PathBuf>, Vec<PathBuf>)>, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "csv")).collect();
    files.sort();
    let name = |p: &PathBuf| p.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
    let (mut wtr, mut wte) = (Vec::new(), Vec::new());
    for f in &files {
        if let Some(n) = number_after(&name(f), "Marzia__") {
            if n <= 24 { wtr.push(f.clone()) } else if n <= 34 { wte.push(f.clone()) }
        }
    }
    let young: Vec<&PathBuf> = files.iter().filter(|f| name(f).starts_with("Young__")).collect();
    let mut subjects: Vec<String> = young.iter().map(|f| { let n = name(f); n[..n.len() - 6].to_string() }).collect();
    subjects.sort();
    subjects.dedup();
    let train_subj: Vec<String> = subjects.iter().take(13).cloned().collect();
    let (mut atr, mut ate) = (Vec::new(), Vec::new());
    for f in young {
        let n = name(f);
        if train_subj.contains(&n[..n.len() - 6].to_string()) { atr.push(f.clone()) } else { ate.push(f.clone()) }
    }
    Ok(vec![("within", wtr, wte), ("across", atr, ate)])
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.iter().find(|a| !a.starts_with("--")).cloned().unwrap_or("both".into());
    let dir = std::env::var("PIPINO_DIR").map(PathBuf::from).unwrap_or_else(|_| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets/walking-pipino/trials")));
    if !dir.exists() {
        println!("walking-pipino not found at {}: skipping", dir.display());
        return Ok(());
    }
    let mut cfg = TrainConfig::default();
    cfg.standing_calibration = args.iter().any(|a| a == "--cal");
    cfg.select_basis = args.iter().any(|a| a == "--select");
    cfg.register_features = !args.iter().any(|a| a == "--noreg");
    if args.iter().any(|a| a == "--nofuse") { cfg.fuse_heel_strike = false; }
    if args.iter().any(|a| a == "--decoupled") { cfg.cip_joint = false; }
    if args.iter().any(|a| a == "--startnow") { cfg.start_at_heel_strike = false; }
    for a in &args {
        if let Some(v) = a.strip_prefix("--noise=") { cfg.obs_noise_scale = v.parse().map_err(|e| format!("{e}"))?; }
        if let Some(v) = a.strip_prefix("--rho=") { cfg.carryover_per_cycle = v.parse().map_err(|e| format!("{e}"))?; }
        if let Some(v) = a.strip_prefix("--mscale=") { cfg.tracker.meas_sd_scale = v.parse().map_err(|e| format!("{e}"))?; }
        if let Some(v) = a.strip_prefix("--racc=") { cfg.tracker.rate_accel_var = v.parse().map_err(|e| format!("{e}"))?; }
        if let Some(v) = a.strip_prefix("--bases=") { cfg.basis = gaitcast_method::basis::Basis::von_mises_auto(v.parse().map_err(|e| format!("{e}"))?, 1.0); }
        if let Some(v) = a.strip_prefix("--q=") { cfg.bip_phase_accel_var = v.parse().map_err(|e| format!("{e}"))?; }
    }
    let methods = PhaseMethod::ALL;
    for (label, tr, te) in splits(&dir)? {
        if which != "both" && which != label {
            continue;
        }
        let train: Vec<Trial> = tr.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let test: Vec<Trial> = te.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let r = evaluate(&train, &test, &methods, 100.0, &cfg).map_err(|e| e.to_string())?;
        println!("== {label}: train {} files, test {} files, {} steps, cal={}", train.len(), test.len(), r.train_steps, cfg.standing_calibration);
        for (m, s) in &r.methods {
            let ch: Vec<String> = s.channels.iter().map(|(n, c)| format!("{n} {:.3}/{:.3}", c.now.nrmse, c.ahead.nrmse)).collect();
            println!(
                "{m:10} now {:.3} ahead {:.3} cov {:.3}/{:.3} r2 {:.2} mape {:.1}% stand {:.3}/{:.3} {:.1} us  [{}]  hs {:.1}+-{:.1}% po {:.1}+-{:.1}%",
                s.nrmse_now, s.nrmse_ahead, s.coverage_2sigma, s.coverage_2sigma_ahead, s.r2_now, s.mape_stance_pct_now, s.nrmse_standing_before, s.nrmse_standing_after, s.us_per_sample, ch.join(", "),
                r.phase.by_method[m].heel_strike_mean_pct, r.phase.by_method[m].heel_strike_sd_pct, r.phase.by_method[m].push_off_mean_pct, r.phase.by_method[m].push_off_sd_pct
            );
        }
        // phase error against the time-linear phase between heel-force heel strikes
        if let Ok(dump) = std::env::var("PIPINO_DUMP") {
            use std::io::Write;
            let mut f = std::fs::File::create(&dump).map_err(|e| e.to_string())?;
            for tr in &r.traces {
                for k in 0..tr.phase.len() {
                    let hs = tr.heel_strikes.contains(&k) as u8;
                    writeln!(f, "{},{},{},{},{},{},{},{},{}", tr.trial, tr.method, k, tr.angle[k], tr.velocity[k], tr.phase[k], hs, tr.measured[0][k], tr.now[0][k].mean).map_err(|e| e.to_string())?;
                }
            }
        }
        let mut by: std::collections::BTreeMap<String, (f64, usize, f64)> = Default::default();
        for tr in &r.traces {
            for w in tr.heel_strikes.windows(2) {
                let len = (w[1] - w[0]) as f64;
                if len > 200.0 { continue; }
                for k in w[0]..w[1] {
                    let truth = (k - w[0]) as f64 / len;
                    let e = gaitcast_method::phase::wrap_diff(tr.phase[k], truth);
                    let ent = by.entry(tr.method.clone()).or_default();
                    if e.is_finite() { ent.0 += e * e; ent.1 += 1; ent.2 += e; }
                }
            }
        }
        for (m, (se, n, s)) in &by { println!("phase {m:10} rms err {:.1}% bias {:.1}%", 100.0 * (se / *n as f64).sqrt(), 100.0 * s / *n as f64); }
        if args.iter().any(|a| a == "--json") {
            println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
        }
    }
    Ok(())
}
