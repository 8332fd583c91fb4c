//! End to end on synthetic walking: evaluation, analyses, JSON shape and the written report.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::f64::consts::TAU;

use gaitcast_method::{Channel, PhaseMethod, TrainConfig, Trial};

/// A walking trial: `stand_secs` standing, then steps at `f_hz`, then standing again.
/// Shank angle and its velocity trace a limit cycle; heel loads just after heel strike
/// (phase 0..0.3), toe around push-off (0.35..0.6).
fn walking_trial(name: &str, secs: f64, stand_secs: f64, f_hz: f64, seed: u64) -> Trial {
    let fs = 100.0;
    let n = (secs * fs) as usize;
    let (mut ang, mut vel, mut heel, mut toe) = (vec![], vec![], vec![], vec![]);
    let mut rng = seed;
    let mut noise = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 33) as f64 / (1u64 << 31) as f64) - 0.5
    };
    for k in 0..n {
        let t = k as f64 / fs;
        let walking = t >= stand_secs && t < secs - stand_secs;
        let ph = if walking {
            ((t - stand_secs) * f_hz).fract()
        } else {
            0.0
        };
        let (a, v) = if walking {
            (
                25.0 * (TAU * ph).sin(),
                25.0 * TAU * f_hz * (TAU * ph).cos(),
            )
        } else {
            (0.0, 0.0)
        };
        ang.push(a + 0.3 * noise());
        vel.push(v + 2.0 * noise());
        let h = if !walking {
            1500.0
        } else if ph < 0.3 {
            3000.0 * (std::f64::consts::PI * ph / 0.3).sin()
        } else {
            0.0
        };
        let to = if !walking {
            1500.0
        } else if (0.35..0.6).contains(&ph) {
            2500.0 * (std::f64::consts::PI * (ph - 0.35) / 0.25).sin()
        } else {
            0.0
        };
        heel.push(h + 20.0 * noise());
        toe.push(to + 20.0 * noise());
    }
    Trial {
        name: name.into(),
        sample_rate_hz: fs,
        imu_raw: vec![],
        observed: vec![
            Channel {
                name: "shank_angle_deg".into(),
                values: ang,
            },
            Channel {
                name: "shank_sag_gyro_dps".into(),
                values: vel,
            },
        ],
        controlled: vec![
            Channel {
                name: "heel_counts".into(),
                values: heel,
            },
            Channel {
                name: "toe_counts".into(),
                values: toe,
            },
        ],
        heel_index: Some(0),
    }
}

#[test]
fn eval_report_and_json_on_synthetic_walking() {
    let train: Vec<Trial> = (0..3)
        .map(|i| walking_trial(&format!("train{i}"), 24.0, 2.0, 0.9 + 0.02 * i as f64, i))
        .collect();
    let test = vec![walking_trial("test0", 20.0, 2.0, 0.92, 99)];
    let methods = [PhaseMethod::Cip, PhaseMethod::Mean];
    let out = gaitcast_eval::run(&train, &test, &methods, 100.0, &TrainConfig::default())
        .expect("eval runs");

    // JSON: one object with the shape plus analyses.
    let v = out.to_json().expect("json");
    for m in ["cip", "mean"] {
        let mr = &v["methods"][m];
        for key in [
            "nrmse_now",
            "nrmse_ahead",
            "coverage_2sigma",
            "us_per_sample",
        ] {
            assert!(mr[key].is_number(), "{m}.{key} missing: {mr}");
        }
        assert!(mr["channels"]["heel_counts"].is_object());
    }
    assert!(v["phase"]["heel_strike_sd_pct"].is_number());
    let rows = v["analyses"]["basis_comparison"]
        .as_array()
        .expect("basis rows");
    assert_eq!(rows.len(), 4 * 3, "4 DOFs x 3 bases");
    for r in rows {
        let gap = r["mean_trajectory"]["gap_pct"].as_f64().expect("gap");
        if r["basis"]
            .as_str()
            .is_some_and(|b| !b.starts_with("Gaussian"))
        {
            assert!(gap < 1e-6, "periodic basis has a gap: {r}");
        }
    }
    let pca = &v["analyses"]["pca"];
    let ex: Vec<f64> = pca["explained"]
        .as_array()
        .expect("explained")
        .iter()
        .filter_map(|x| x.as_f64())
        .collect();
    assert_eq!(ex.len(), 4);
    assert!((ex.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    // The synthetic limit cycle is a circle: angle and velocity alone span two components,
    // and the forces follow the phase, so the first two carry most of the variance.
    assert!(ex[0] + ex[1] > 0.7, "{ex:?}");

    check_decomposition(&v["error_decomposition"]);

    // Standing: the test trial stands 2 s before and after walking.
    let sb = out
        .standing
        .iter()
        .find(|s| s.method == "cip")
        .expect("cip standing");
    assert!(sb.before_secs > 1.0 && sb.after_secs > 1.0, "{sb:?}");

    let dir = tempfile::tempdir().expect("tmp");
    let ctx = gaitcast_eval::ReportContext {
        command: "gaitcast eval ...".into(),
        train_ids: vec!["a".into()],
        test_ids: vec!["b".into()],
        title: String::new(),
    };
    let files = gaitcast_eval::write_report(&out, dir.path(), &ctx).expect("report");
    let names: Vec<String> = files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().to_string()))
        .collect();
    assert_eq!(
        names,
        [
            "step.png",
            "limit_cycle.png",
            "phase_surface.png",
            "report.md"
        ]
    );
    let md = std::fs::read_to_string(&files[3]).expect("report.md");
    assert!(md.contains("## Where the error is"), "{md}");
    assert!(md.contains("by the step's place in its trial"), "{md}");
    assert!(md.contains("Stride floor: heel_counts"), "{md}");
    for f in &files[..3] {
        let bytes = std::fs::read(f).expect("png");
        assert!(
            bytes.len() > 2000,
            "{} is only {} bytes",
            f.display(),
            bytes.len()
        );
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            f.display()
        );
    }
    let md = std::fs::read_to_string(dir.path().join("report.md")).expect("md");
    for needle in [
        "| cip |",
        "| mean |",
        "Phase coherence",
        "Table 5.2",
        "PCA",
        "stance",
        "standing calibration: **not used**",
        "![",
        "step.png",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
}

/// Where the error is (`error_decomposition` of the JSON of synthetic walking).
fn check_decomposition(d: &serde_json::Value) {
    // Where the error is: on synthetic walking every step of the test trial enters, each
    // oracle can only lower the method's error, and both together lower it most.
    assert!(d["steps"].as_u64().is_some_and(|n| n >= 10), "{d}");
    assert_eq!(d["trials"].as_u64(), Some(1), "{d}");
    for m in ["cip", "mean"] {
        let o = &d["methods"][m]["mean"];
        let g = |k: &str| o[k].as_f64().unwrap_or(f64::NAN);
        let p = g("as_predicted");
        assert!(p.is_finite() && p > 0.0, "{m}: {o}");
        for k in ["oracle_timing", "oracle_amplitude"] {
            assert!(g(k) <= p + 1e-12, "{m}: {k} above as predicted: {o}");
            assert!(g("oracle_both") <= g(k) + 1e-12, "{m}: both above {k}: {o}");
        }
    }
    assert!(
        d["stride_floor_mean"].as_f64().is_some_and(|f| f > 0.0),
        "{d}"
    );
    // By place: one first and one last step, the rest in the middle, all of the steps.
    let pos = &d["methods"]["cip"]["by_position"];
    let counts: Vec<u64> = (0..3).filter_map(|i| pos["steps"][i].as_u64()).collect();
    assert_eq!(counts.len(), 3, "{pos}");
    assert_eq!((counts[0], counts[2]), (1, 1), "{pos}");
    assert_eq!(
        counts.iter().sum::<u64>(),
        d["steps"].as_u64().unwrap_or(0),
        "{pos}"
    );
    assert!(pos["middle"].as_f64().is_some_and(|x| x > 0.0), "{pos}");
}
