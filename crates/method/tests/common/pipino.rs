//! Reading the walking-pipino CSVs (shared by the dev harness and the real-data test).
//! Plain std parsing; this is test/example code, the library does no I/O.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use gaitcast_method::{with_estimated_angle, Channel, Trial};

/// The dataset folder: $PIPINO_DIR, else ../shared/datasets/walking-pipino/trials relative to
/// the repository root. `None` if absent.
pub fn dataset_dir() -> Option<PathBuf> {
    let dir = std::env::var("PIPINO_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../../shared/datasets/walking-pipino/trials"
            ))
        });
    dir.exists().then_some(dir)
}

/// One per-leg CSV as a Trial: observed = [estimated shank angle, sagittal gyro], controlled =
/// [toe, heel] counts, heel_index 1.
pub fn read_trial(path: &Path) -> Result<Trial, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (ln, line) in lines.enumerate() {
        for (i, f) in line.split(',').enumerate() {
            let v = f.trim().parse::<f64>().map_err(|e| {
                format!("{}: line {} column {}: {e}", path.display(), ln + 2, i + 1)
            })?;
            if let Some(c) = cols.get_mut(i) {
                c.push(v);
            }
        }
    }
    let col = |name: &str| -> Result<Vec<f64>, String> {
        let i = header
            .iter()
            .position(|h| *h == name)
            .ok_or(format!("{}: no column {name}", path.display()))?;
        Ok(cols[i].clone())
    };
    let imu_raw = [
        "shank_gyro_x_dps",
        "shank_gyro_y_dps",
        "shank_gyro_z_dps",
        "shank_acc_x_ms2",
        "shank_acc_y_ms2",
        "shank_acc_z_ms2",
    ]
    .iter()
    .map(|n| {
        Ok(Channel {
            name: n.to_string(),
            values: col(n)?,
        })
    })
    .collect::<Result<Vec<_>, String>>()?;
    let t = Trial {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        sample_rate_hz: 100.0,
        imu_raw,
        observed: vec![Channel {
            name: "shank_sag_gyro_dps".into(),
            values: col("shank_sag_gyro_dps")?,
        }],
        controlled: vec![
            Channel {
                name: "toe_counts".into(),
                values: col("fsr_toe_raw")?,
            },
            Channel {
                name: "heel_counts".into(),
                values: col("fsr_heel_raw")?,
            },
        ],
        heel_index: Some(1),
    };
    with_estimated_angle(&t).map_err(|e| e.to_string())
}

pub fn number_after(name: &str, prefix: &str) -> Option<u32> {
    name.strip_prefix(prefix)?.split('_').next()?.parse().ok()
}

/// The two splits: (label, train files, test files).
pub fn splits(dir: &Path) -> Result<Vec<(&'static str, Vec<PathBuf>, Vec<PathBuf>)>, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    let name = |p: &PathBuf| {
        p.file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default()
    };
    let (mut wtr, mut wte) = (Vec::new(), Vec::new());
    for f in &files {
        if let Some(n) = number_after(&name(f), "Marzia__") {
            if n <= 24 {
                wtr.push(f.clone())
            } else if n <= 34 {
                wte.push(f.clone())
            }
        }
    }
    let young: Vec<&PathBuf> = files
        .iter()
        .filter(|f| name(f).starts_with("Young__"))
        .collect();
    let mut subjects: Vec<String> = young
        .iter()
        .map(|f| {
            let n = name(f);
            n[..n.len() - 6].to_string()
        })
        .collect();
    subjects.sort();
    subjects.dedup();
    let train_subj: Vec<String> = subjects.iter().take(13).cloned().collect();
    let (mut atr, mut ate) = (Vec::new(), Vec::new());
    for f in young {
        let n = name(f);
        if train_subj.contains(&n[..n.len() - 6].to_string()) {
            atr.push(f.clone())
        } else {
            ate.push(f.clone())
        }
    }
    Ok(vec![("within", wtr, wte), ("across", atr, ate)])
}
