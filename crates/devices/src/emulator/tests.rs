//! Emulator tests: determinism, and that conditions differ the way docs/emulator.md says.

use super::*;
use crate::protocol::{DecodeEvent, StreamDecoder};
use crate::sample::AssembledFrame;

fn engine_bytes(seed: u64, steps: usize, state: EmulatorState) -> Vec<u8> {
    let mut e = EmulatorEngine::new(&DeviceRole::ALL, EmulatorControl::new(state), seed);
    let mut out = Vec::new();
    for _ in 0..steps {
        if let Some(b) = e.step() {
            out.push(role_index(b.role) as u8);
            out.extend(b.bytes);
        }
    }
    out
}

#[test]
fn same_seed_gives_the_same_bytes_and_another_seed_does_not() {
    let mut faulty = EmulatorState::default();
    faulty.faults[0].garbage = true;
    faulty.faults[3].dropout = true;
    let a = engine_bytes(42, 4000, faulty.clone());
    let b = engine_bytes(42, 4000, faulty.clone());
    let c = engine_bytes(43, 4000, faulty);
    assert_eq!(a, b);
    assert_ne!(a, c);
    let fa: Vec<_> = generate_frames(GaitCondition::stairs(), 0.2, 5).collect();
    let fb: Vec<_> = generate_frames(GaitCondition::stairs(), 0.2, 5).collect();
    assert_eq!(fa.len(), 1200);
    assert_eq!(fa, fb);
}

#[test]
fn engine_bytes_decode_with_device_clocks_and_faults_counted() {
    let mut state = EmulatorState::default();
    state.faults[role_index(DeviceRole::RightShoe)].dropout = true;
    state.faults[role_index(DeviceRole::LeftImu)].garbage = true;
    let mut e = EmulatorEngine::new(&DeviceRole::ALL, EmulatorControl::new(state), 9);
    let mut decoders: Vec<StreamDecoder> = (0..4).map(|_| StreamDecoder::new()).collect();
    let mut samples = [0u32; 4];
    for _ in 0..4 * 3000 {
        let Some(b) = e.step() else { break };
        let i = role_index(b.role);
        decoders[i].feed(&b.bytes, |ev| {
            if let DecodeEvent::Frame { frame, .. } = ev {
                if !matches!(frame.payload, Payload::Hello(_)) {
                    samples[i] += 1;
                }
            }
        });
    }
    // clean devices deliver every one of their ~3000 samples
    assert!(samples[1] >= 2990 && samples[2] >= 2990, "{samples:?}");
    let rs = decoders[3].stats();
    let lost = rs.seq_gaps as f64 / (rs.seq_gaps as f64 + f64::from(samples[3]));
    assert!(
        (lost - DROPOUT_FRACTION).abs() < 0.05,
        "dropout fraction {lost}"
    );
    let li = decoders[0].stats();
    assert!(
        li.crc_errors + li.framing_errors > 50,
        "garbage shows as bad frames: {li:?}"
    );
    assert!(
        samples[0] > 2500,
        "garbage costs few frames: {}",
        samples[0]
    );
}

/// Gait measures of one leg from assembled frames, measured the way a lab would.
#[derive(Debug)]
struct Measures {
    cadence_spm: f64,
    stance_fraction: f64,
    /// Mean over steps of peak heel / peak toe.
    heel_toe_ratio: f64,
    /// Mean stance-normalised time of the peak of toe + met sensors.
    forefoot_peak_time: f64,
    tibia_range_deg: f64,
    tibia_mean_deg: f64,
    first_peak_time: f64,
}

fn measure(frames: &[AssembledFrame]) -> Measures {
    let total: Vec<f64> = frames
        .iter()
        .map(|f| f.left_shoe.map_or(0.0, |s| s.counts.iter().sum()))
        .collect();
    let max = total.iter().cloned().fold(f64::MIN, f64::max);
    let min = total.iter().cloned().fold(f64::MAX, f64::min);
    // Tekscan-style stance threshold: min + 10 % of the range.
    let thr = min + 0.1 * (max - min);
    let on: Vec<bool> = total.iter().map(|&t| t > thr).collect();
    let onsets: Vec<usize> = (1..on.len()).filter(|&i| on[i] && !on[i - 1]).collect();
    let stance_fraction = on.iter().filter(|&&b| b).count() as f64 / on.len() as f64;
    let span_s = (onsets[onsets.len() - 1] - onsets[0]) as f64 * 0.01;
    let cadence_spm = 2.0 * (onsets.len() - 1) as f64 / span_s * 60.0;
    let mut ratios = Vec::new();
    let mut fore_t = Vec::new();
    let mut first_t = Vec::new();
    for w in onsets.windows(2) {
        let stance: Vec<usize> = (w[0]..w[1]).take_while(|&i| on[i]).collect();
        let n = stance.len() as f64;
        let get = |i: usize, k: usize| frames[i].left_shoe.map_or(0.0, |s| s.counts[k]);
        let heel = stance.iter().map(|&i| get(i, 0)).fold(0.0, f64::max);
        let toe = stance.iter().map(|&i| get(i, 1)).fold(0.0, f64::max);
        ratios.push(heel / toe.max(1.0));
        let fore: Vec<f64> = stance
            .iter()
            .map(|&i| get(i, 1) + get(i, 2) + get(i, 3))
            .collect();
        let (imax, _) =
            fore.iter()
                .enumerate()
                .fold((0, f64::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        fore_t.push(imax as f64 / n);
        let tot: Vec<f64> = stance.iter().map(|&i| total[i]).collect();
        let (jmax, _) = tot[..tot.len() / 2]
            .iter()
            .enumerate()
            .fold((0, f64::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        first_t.push(jmax as f64 / n);
    }
    let angle: Vec<f64> = frames
        .iter()
        .filter_map(|f| {
            f.left_imu
                .map(|s| crate::sample::fused_sagittal_angle_deg(&s))
        })
        .collect();
    let amax = angle.iter().cloned().fold(f64::MIN, f64::max);
    let amin = angle.iter().cloned().fold(f64::MAX, f64::min);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    Measures {
        cadence_spm,
        stance_fraction,
        heel_toe_ratio: mean(&ratios),
        forefoot_peak_time: mean(&fore_t),
        tibia_range_deg: amax - amin,
        tibia_mean_deg: mean(&angle),
        first_peak_time: mean(&first_t),
    }
}

#[test]
fn conditions_differ_as_documented() {
    let level = measure(&generate_frames(GaitCondition::level(3.0), 1.0, 1).collect::<Vec<_>>());
    let slow = measure(&generate_frames(GaitCondition::level(1.8), 1.0, 1).collect::<Vec<_>>());
    let incline =
        measure(&generate_frames(GaitCondition::incline(3.0, 6.0), 1.0, 1).collect::<Vec<_>>());
    let stairs = measure(&generate_frames(GaitCondition::stairs(), 1.0, 1).collect::<Vec<_>>());
    println!("level {level:?}\nslow {slow:?}\nincline {incline:?}\nstairs {stairs:?}");
    // Cadence: ~105-110 steps/min at 3.0 mph, lower at 1.8 mph, lowest on stairs.
    assert!((100.0..115.0).contains(&level.cadence_spm), "{level:?}");
    assert!(slow.cadence_spm < level.cadence_spm - 8.0);
    assert!(stairs.cadence_spm < level.cadence_spm - 10.0);
    // Stance fraction ~0.6 on level, longer when slower.
    assert!((0.5..0.66).contains(&level.stance_fraction), "{level:?}");
    assert!(slow.stance_fraction > level.stance_fraction + 0.01);
    // Level: heel-first (heel peak above toe peak), first peak in early stance.
    assert!(level.heel_toe_ratio > 1.2, "{level:?}");
    assert!(level.first_peak_time < 0.3);
    // Incline: less heel, forefoot peak later.
    assert!(
        incline.heel_toe_ratio < 0.8 * level.heel_toe_ratio,
        "{incline:?}"
    );
    assert!(incline.forefoot_peak_time > level.forefoot_peak_time + 0.015);
    // Stairs: forefoot dominant, little heel.
    assert!(stairs.heel_toe_ratio < 0.3, "{stairs:?}");
    // Tibia: smaller range on stairs, mostly proximal-forward (negative) there.
    assert!(
        level.tibia_range_deg > 60.0 && level.tibia_range_deg < 80.0,
        "{level:?}"
    );
    assert!(stairs.tibia_range_deg < level.tibia_range_deg - 10.0);
    assert!(stairs.tibia_mean_deg < level.tibia_mean_deg - 8.0);
}

#[test]
fn physical_faults_show_in_the_signals() {
    let run = |state: EmulatorState| -> Vec<AssembledFrame> {
        let mut g = FrameGenerator::new(state.condition, 3);
        for leg in Leg::BOTH {
            g.synth_mut().set_faults(leg, state.leg_faults(leg));
        }
        g.take(3000).collect()
    };
    let base = run(EmulatorState::default());
    let mut slip = EmulatorState::default();
    slip.faults[role_index(DeviceRole::LeftImu)].slip = true;
    let mut preload = EmulatorState::default();
    preload.faults[role_index(DeviceRole::LeftShoe)].preload = true;
    let mut off = EmulatorState::default();
    off.faults[role_index(DeviceRole::LeftShoe)].foot_off_ground = true;
    let mean = |fr: &[AssembledFrame], f: &dyn Fn(&AssembledFrame) -> f64| {
        fr.iter().map(f).sum::<f64>() / fr.len() as f64
    };
    let angle = |f: &AssembledFrame| f.left_imu.map_or(0.0, |s| s.euler_deg[2]);
    let shift = mean(&run(slip), &angle) - mean(&base, &angle);
    assert!(
        (shift - SLIP_DEG).abs() < 1.0,
        "slip shifts the mean angle by {shift}"
    );
    let min_met = |fr: &[AssembledFrame]| {
        fr.iter()
            .map(|f| f.left_shoe.map_or(0.0, |s| s.counts[2]))
            .fold(f64::MAX, f64::min)
    };
    let pre = run(preload);
    assert!(
        min_met(&pre) > min_met(&base) + 250.0,
        "preload raises the swing floor"
    );
    let hanging = run(off);
    let max_total = hanging
        .iter()
        .map(|f| f.left_shoe.map_or(0.0, |s| s.counts.iter().sum::<f64>()))
        .fold(0.0, f64::max);
    assert!(
        max_total < 200.0,
        "foot off the ground reads near zero: {max_total}"
    );
    let right_total = hanging
        .iter()
        .map(|f| f.right_shoe.map_or(0.0, |s| s.counts.iter().sum::<f64>()))
        .fold(0.0, f64::max);
    assert!(right_total > 2000.0, "the other leg keeps walking");
}

#[test]
fn control_validates_requests_and_keeps_the_old_state_on_error() {
    let ctl = EmulatorControl::default();
    let bad = EmulatorRequest {
        speed_mph: Some(9.0),
        ..Default::default()
    };
    assert!(ctl.apply(&bad).is_err());
    assert_eq!(ctl.state(), EmulatorState::default());
    let req = EmulatorRequest {
        condition: Some("incline".into()),
        grade_pct: Some(3.0),
        ..Default::default()
    };
    let s = ctl.apply(&req).expect("valid");
    assert_eq!(s.condition, GaitCondition::incline(3.0, 3.0));
    let req = EmulatorRequest {
        faults: Some(EmulatorFaults {
            unplug: true,
            ..Default::default()
        }),
        device: Some(DeviceRole::RightImu),
        ..Default::default()
    };
    let s = ctl.apply(&req).expect("valid");
    assert!(s.faults(DeviceRole::RightImu).unplug);
    assert!(!s.faults(DeviceRole::LeftImu).unplug);
    let s = ctl
        .apply(&EmulatorRequest {
            speed_mph: Some(2.0),
            ..Default::default()
        })
        .expect("speed only");
    assert_eq!(
        s.condition,
        GaitCondition::incline(2.0, 3.0),
        "speed change keeps the grade"
    );
    let s = ctl
        .apply(&EmulatorRequest {
            condition: Some("level".into()),
            ..Default::default()
        })
        .expect("level");
    assert_eq!(
        s.condition,
        GaitCondition::level(2.0),
        "back to level keeps the speed, grade 0"
    );
    let s = ctl
        .apply(&EmulatorRequest {
            condition: Some("stairs".into()),
            ..Default::default()
        })
        .expect("stairs");
    assert_eq!(s.condition, GaitCondition::stairs());
}

/// The emulated devices' clocks, decoded and synced with a simulated Bluetooth latency
/// (2 ms + exponential 6 ms, 1 % of frames 40 ms late), come out at their true drift.
#[test]
fn clock_sync_recovers_the_emulated_device_clocks() {
    use rand_distr::{Distribution, Exp};
    let mut e = EmulatorEngine::new(
        &[DeviceRole::LeftImu, DeviceRole::RightShoe],
        EmulatorControl::default(),
        21,
    );
    let mut rng = rand::rngs::SmallRng::seed_from_u64(99);
    let lat = Exp::new(1.0 / 6.0).expect("rate");
    let mut syncs = [
        crate::clock::ClockSync::new(),
        crate::clock::ClockSync::new(),
    ];
    let mut decs = [StreamDecoder::new(), StreamDecoder::new()];
    let host0 = 1.7e12;
    let mut worst = [0.0f64; 2];
    for _ in 0..2 * 30_000 {
        let Some(b) = e.step() else { break };
        let i = usize::from(b.role == DeviceRole::RightShoe);
        let true_ms = host0 + b.t_s * 1000.0;
        let arrival =
            true_ms + 2.0 + lat.sample(&mut rng) + if rng.random_bool(0.01) { 40.0 } else { 0.0 };
        let mut stamps = Vec::new();
        decs[i].feed(&b.bytes, |ev| {
            if let DecodeEvent::Frame { frame, .. } = ev {
                if !matches!(frame.payload, Payload::Hello(_)) {
                    stamps.push(frame.device_ms);
                }
            }
        });
        for d in stamps {
            let est = syncs[i].observe(d, arrival);
            if b.t_s > 20.0 {
                worst[i] = worst[i].max((est - (true_ms + 2.0)).abs());
            }
        }
    }
    for (i, role) in [DeviceRole::LeftImu, DeviceRole::RightShoe]
        .into_iter()
        .enumerate()
    {
        let (_, drift) = e.device_clock(role).expect("device");
        // device clock slow by `drift` ppm: host minus device grows by drift ppm
        let est = syncs[i].drift_ppm().expect("drift");
        assert!(
            (est - drift).abs() < 5.0,
            "{role:?}: estimated {est} ppm, true {drift} ppm"
        );
        assert!(
            worst[i] < 1.5,
            "{role:?}: samples placed within {} ms of true time + min latency",
            worst[i]
        );
    }
}
