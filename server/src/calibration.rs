//! Calibration state: shoe tare offsets (lacing) and IMU mount references (fitting).
//!
//! The pipeline calls [`Calibration::observe`] once per frame: it remembers the last
//! [`WINDOW_FRAMES`] raw readings per leg and returns the offsets to apply. Tare and mount
//! average that window (gaps skipped) so one noisy sample does not set the zero.
//!
//! Both are guarded (thesis 3.3, [`gaitcast_wire::guards`]): a mount reference needs the
//! shank still over the last second, a tare needs the foot off the ground (shank still, heel
//! unloaded). A request may override its guard explicitly; the override is logged and listed
//! in [`CalibrationState::overrides`] (so it lands in the session metadata too).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use gaitcast_wire::guards::{self, FootState};
use gaitcast_wire::{
    CalibrationOverride, CalibrationState, ClearMountRequest, Leg, LegCalibration, MountReference,
    MountRequest, SubjectMount, TareRequest,
};

use crate::axes_check::AxesWatch;
use crate::source::LegInput;

/// Averaging window: 0.5 s at 100 Hz.
pub const WINDOW_FRAMES: usize = 50;
/// Fewest valid samples in the window for a tare or mount to be taken.
pub const MIN_SAMPLES: usize = 10;
/// Frames over which the guards judge stillness and load: [`guards::STILL_WINDOW_SECS`] at
/// 100 Hz.
pub const GUARD_WINDOW_FRAMES: usize = 100;
/// Most overrides kept in the state (oldest dropped).
pub const MAX_OVERRIDES: usize = 50;

/// Why a calibration request failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("no {what} data from the {leg} leg in the last 0.5 s ({got} of {WINDOW_FRAMES} frames, need {MIN_SAMPLES}): is the device streaming?")]
    NotEnoughData {
        leg: &'static str,
        what: &'static str,
        got: usize,
    },
    #[error("the {leg} shank is not still ({detail}): have the subject stand still for {secs:.0} s (|angular velocity| <= {max:.0} deg/s), or save with the override", secs = guards::STILL_WINDOW_SECS, max = guards::STILL_MAX_VEL_DPS)]
    NotStill { leg: &'static str, detail: String },
    #[error("the {leg} foot is not off the ground ({detail}): lift the foot and hold it still, or tare with the override")]
    NotOffGround { leg: &'static str, detail: String },
    #[error("subject {0:?} is not a valid id (letters, digits, _ . -)")]
    BadSubject(String),
    #[error("could not read subject reference {path}: {source}")]
    ReadSubject {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("subject reference {path} is not valid JSON: {source}")]
    ParseSubject {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("could not save subject reference {path}: {source}")]
    WriteSubject {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("could not save the calibration in use to {path}: {source}")]
    WriteState {
        path: PathBuf,
        source: std::io::Error,
    },
}

#[derive(Default)]
struct LegWindow {
    shoe_raw_counts: VecDeque<[f64; 4]>,
    /// (angle_deg, tilt_frontal_deg)
    imu_deg: VecDeque<(f64, f64)>,
    /// Sagittal angular velocity (deg/s), last [`GUARD_WINDOW_FRAMES`].
    vel_dps: VecDeque<f64>,
    /// Raw heel reading (counts), last [`GUARD_WINDOW_FRAMES`].
    heel_raw_counts: VecDeque<f64>,
}

impl LegWindow {
    fn push(&mut self, input: &LegInput) {
        if let Some(shoe) = input.shoe_raw_counts {
            push_bounded(&mut self.shoe_raw_counts, shoe, WINDOW_FRAMES);
            push_bounded(
                &mut self.heel_raw_counts,
                shoe[guards::HEEL],
                GUARD_WINDOW_FRAMES,
            );
        }
        if let Some(imu) = input.imu {
            push_bounded(
                &mut self.imu_deg,
                (imu.angle_deg, imu.tilt_frontal_deg),
                WINDOW_FRAMES,
            );
            push_bounded(&mut self.vel_dps, imu.sag_gyro_dps, GUARD_WINDOW_FRAMES);
        }
    }

    /// The stand-still guard: `Err(what is wrong)` unless the shank is still.
    fn still(&self) -> Result<(), String> {
        match guards::is_still(self.vel_dps.iter().copied()) {
            Some(true) => Ok(()),
            Some(false) => {
                let max = self.vel_dps.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                Err(format!("|angular velocity| up to {max:.0} deg/s"))
            }
            None => Err(format!(
                "{} of {} velocity samples in the last second",
                self.vel_dps.len(),
                guards::STILL_MIN_SAMPLES
            )),
        }
    }

    /// The off-the-ground guard: `Err(what is wrong)` unless the foot is off the ground.
    fn off_ground(&self) -> Result<(), String> {
        match guards::foot_state(
            self.vel_dps.iter().copied(),
            self.heel_raw_counts.iter().copied(),
        ) {
            FootState::OffGround => Ok(()),
            FootState::NoData => Err("not enough IMU and shoe data in the last second".into()),
            FootState::Moving => Err(format!(
                "the shank moves: {}",
                self.still().err().unwrap_or_default()
            )),
            FootState::OnGround { heel_counts } => Err(format!(
                "heel loaded, {heel_counts:.0} raw counts > {:.0}",
                guards::OFF_GROUND_MAX_HEEL_COUNTS
            )),
        }
    }
}

fn push_bounded<T>(q: &mut VecDeque<T>, value: T, capacity: usize) {
    if q.len() >= capacity {
        q.pop_front();
    }
    q.push_back(value);
}

/// Records an override (bounded list) and logs it.
fn note_override(
    state: &mut CalibrationState,
    action: &str,
    leg: Leg,
    condition: String,
    now_ms: f64,
) {
    tracing::warn!(action, leg = leg.as_str(), %condition, "calibration guard overridden");
    if state.overrides.len() >= MAX_OVERRIDES {
        state.overrides.remove(0);
    }
    state.overrides.push(CalibrationOverride {
        action: action.to_string(),
        leg,
        condition,
        taken_ms: now_ms,
    });
}

struct Inner {
    state: CalibrationState,
    windows: [LegWindow; 2],
    /// The live IMU axes checks ([`crate::axes_check`]), `[left, right]`.
    axes: [AxesWatch; 2],
}

/// Shared calibration state (pipeline thread + API handlers).
pub struct Calibration {
    inner: Mutex<Inner>,
    subjects_dir: PathBuf,
    /// Where the calibration in use is kept across restarts ([`Calibration::persist`]).
    state_file: Option<PathBuf>,
}

/// File name of the calibration in use, in the recordings folder.
pub const STATE_FILE: &str = "calibration.json";

fn leg_index(leg: Leg) -> usize {
    match leg {
        Leg::Left => 0,
        Leg::Right => 1,
    }
}

fn legs_of(leg: Option<Leg>) -> Vec<Leg> {
    leg.map_or_else(|| Leg::BOTH.to_vec(), |l| vec![l])
}

impl Calibration {
    /// `subjects_dir`: where `<subject>.json` mount references live.
    pub fn new(subjects_dir: PathBuf) -> Self {
        Self {
            inner: Mutex::new(Inner {
                state: CalibrationState::default(),
                windows: Default::default(),
                axes: Default::default(),
            }),
            subjects_dir,
            state_file: None,
        }
    }

    /// As [`Calibration::new`], keeping the calibration in use in `state_file` and restoring
    /// it from there now. The outcome is in [`CalibrationState::notice`] (and the log).
    pub fn persistent(subjects_dir: PathBuf, state_file: PathBuf) -> Self {
        let mut cal = Self::new(subjects_dir);
        let restored = match std::fs::read(&state_file) {
            Ok(bytes) => match serde_json::from_slice::<CalibrationState>(&bytes) {
                Ok(mut saved) => {
                    // The axes checks are of the data before the restart: checked again live.
                    saved.left.imu_axes = None;
                    saved.right.imu_axes = None;
                    saved.notice = Some(format!(
                        "tare and mount references restored from {} (saved before the restart)",
                        state_file.display()
                    ));
                    tracing::info!(file = %state_file.display(), "calibration restored");
                    Some(saved)
                }
                Err(e) => Some(lost_calibration(&state_file, &e)),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => Some(lost_calibration(&state_file, &e)),
        };
        if let Some(state) = restored {
            cal.lock().state = state;
        }
        cal.state_file = Some(state_file);
        cal
    }

    /// Saves the calibration in use (temp file + rename) so a restart restores it. Call after
    /// every change, off the async workers (it writes a file).
    pub fn persist(&self) -> Result<(), CalibrationError> {
        let Some(path) = &self.state_file else {
            return Ok(());
        };
        let state = {
            let mut inner = self.lock();
            inner.state.notice = None;
            inner.state.clone()
        };
        let write = || -> std::io::Result<()> {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            let text = serde_json::to_vec_pretty(&state).map_err(std::io::Error::other)?;
            let tmp = path.with_extension("json.tmp");
            std::fs::write(&tmp, text)?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|source| CalibrationError::WriteState {
            path: path.clone(),
            source,
        })
    }

    /// Records this frame's raw readings and returns the calibration to apply, `[left, right]`.
    /// Also feeds each leg's IMU axes check ([`crate::axes_check`]), whose latest verdict is
    /// in [`LegCalibration::imu_axes`].
    pub fn observe(&self, legs: &[LegInput; 2]) -> [LegCalibration; 2] {
        let mut inner = self.lock();
        inner.windows[0].push(&legs[0]);
        inner.windows[1].push(&legs[1]);
        for (i, leg) in Leg::BOTH.into_iter().enumerate() {
            if let Some(v) = inner.axes[i].push(legs[i].imu.as_ref(), gaitcast_wire::now_ms()) {
                let cal = leg_cal_mut(&mut inner.state, leg);
                if cal.imu_axes.as_ref().map(|c| (c.matches_lab, &c.message))
                    != Some((v.matches_lab, &v.message))
                {
                    let side = format!("{leg:?}");
                    if v.matches_lab {
                        tracing::info!(leg = %side, check = %v.message, "IMU axes");
                    } else {
                        tracing::warn!(leg = %side, check = %v.message, "IMU axes differ from the lab convention");
                    }
                }
                cal.imu_axes = Some(v);
            }
        }
        [inner.state.left.clone(), inner.state.right.clone()]
    }

    pub fn state(&self) -> CalibrationState {
        self.lock().state.clone()
    }

    /// Sets the tare of `req.leg` (None = both) to the mean raw shoe reading of the last
    /// 0.5 s. Every requested foot must be off the ground ([`guards::foot_state`]) unless
    /// `req.override_off_ground`, and must have data; else nothing changes.
    pub fn tare(
        &self,
        req: &TareRequest,
        now_ms: f64,
    ) -> Result<CalibrationState, CalibrationError> {
        let mut inner = self.lock();
        let mut offsets = Vec::new();
        let mut overridden = Vec::new();
        for leg in legs_of(req.leg) {
            let leg_window = &inner.windows[leg_index(leg)];
            let window = &leg_window.shoe_raw_counts;
            if window.len() < MIN_SAMPLES {
                return Err(CalibrationError::NotEnoughData {
                    leg: leg.as_str(),
                    what: "shoe",
                    got: window.len(),
                });
            }
            if let Err(detail) = leg_window.off_ground() {
                if !req.override_off_ground {
                    return Err(CalibrationError::NotOffGround {
                        leg: leg.as_str(),
                        detail,
                    });
                }
                overridden.push((leg, detail));
            }
            offsets.push((leg, mean4(window.iter())));
        }
        for (leg, detail) in overridden {
            note_override(
                &mut inner.state,
                "tare",
                leg,
                format!("foot not off the ground: {detail}"),
                now_ms,
            );
        }
        for (leg, tare) in offsets {
            let cal = leg_cal_mut(&mut inner.state, leg);
            cal.tare_counts = tare;
            cal.tare_taken_ms = Some(now_ms);
        }
        Ok(inner.state.clone())
    }

    /// Sets each requested IMU's mount reference to its mean angle and tilt over the last
    /// 0.5 s. With a subject, the previous saved reference is loaded for comparison
    /// (`subject_reference`) and the new one saved in its place.
    pub fn mount(
        &self,
        req: &MountRequest,
        now_ms: f64,
    ) -> Result<CalibrationState, CalibrationError> {
        if let Some(subject) = &req.subject {
            crate::ids::validate_id("subject", subject)
                .map_err(|_| CalibrationError::BadSubject(subject.clone()))?;
        }
        let mut inner = self.lock();
        let mut refs = Vec::new();
        let mut overridden = Vec::new();
        for leg in legs_of(req.leg) {
            let leg_window = &inner.windows[leg_index(leg)];
            let window = &leg_window.imu_deg;
            if window.len() < MIN_SAMPLES {
                return Err(CalibrationError::NotEnoughData {
                    leg: leg.as_str(),
                    what: "IMU",
                    got: window.len(),
                });
            }
            if let Err(detail) = leg_window.still() {
                if !req.override_still {
                    return Err(CalibrationError::NotStill {
                        leg: leg.as_str(),
                        detail,
                    });
                }
                overridden.push((leg, detail));
            }
            let n = window.len() as f64;
            let distance = match leg {
                Leg::Left => req.left_distance_above_ankle_cm,
                Leg::Right => req.right_distance_above_ankle_cm,
            };
            refs.push((
                leg,
                MountReference {
                    angle_offset_deg: window.iter().map(|w| w.0).sum::<f64>() / n,
                    tilt_reference_deg: window.iter().map(|w| w.1).sum::<f64>() / n,
                    distance_above_ankle_cm: distance,
                    taken_ms: now_ms,
                },
            ));
        }
        for (leg, detail) in overridden {
            let condition = format!("shank not still: {detail}");
            note_override(&mut inner.state, "mount", leg, condition, now_ms);
        }
        for (leg, mount) in &refs {
            leg_cal_mut(&mut inner.state, *leg).mount = Some(mount.clone());
        }
        if let Some(subject) = &req.subject {
            let previous = self.load_subject(subject)?;
            let mut saved = previous.clone().unwrap_or_else(|| SubjectMount {
                subject: subject.clone(),
                ..Default::default()
            });
            for (leg, mount) in refs {
                match leg {
                    Leg::Left => saved.left = Some(mount),
                    Leg::Right => saved.right = Some(mount),
                }
            }
            self.save_subject(&saved)?;
            inner.state.subject = Some(subject.clone());
            inner.state.subject_reference = previous;
        }
        Ok(inner.state.clone())
    }

    /// Forgets the mount reference of `req.leg` (None = both): the live angle is no longer
    /// offset. With a subject, that leg is also deleted from the subject's saved reference.
    pub fn clear_mount(
        &self,
        req: &ClearMountRequest,
    ) -> Result<CalibrationState, CalibrationError> {
        if let Some(subject) = &req.subject {
            crate::ids::validate_id("subject", subject)
                .map_err(|_| CalibrationError::BadSubject(subject.clone()))?;
        }
        let mut inner = self.lock();
        let legs = legs_of(req.leg);
        for &leg in &legs {
            leg_cal_mut(&mut inner.state, leg).mount = None;
        }
        if let Some(subject) = &req.subject {
            if let Some(mut saved) = self.load_subject(subject)? {
                for &leg in &legs {
                    match leg {
                        Leg::Left => saved.left = None,
                        Leg::Right => saved.right = None,
                    }
                }
                self.save_subject(&saved)?;
                if inner.state.subject.as_deref() == Some(subject.as_str()) {
                    inner.state.subject_reference = Some(saved);
                }
            }
        }
        tracing::info!(legs = ?legs, subject = ?req.subject, "mount reference cleared");
        Ok(inner.state.clone())
    }

    /// Loads a subject's saved reference into the state (for `GET /api/calibration?subject=`).
    pub fn select_subject(&self, subject: &str) -> Result<CalibrationState, CalibrationError> {
        crate::ids::validate_id("subject", subject)
            .map_err(|_| CalibrationError::BadSubject(subject.to_string()))?;
        let saved = self.load_subject(subject)?;
        let mut inner = self.lock();
        inner.state.subject = Some(subject.to_string());
        inner.state.subject_reference = saved;
        Ok(inner.state.clone())
    }

    fn subject_path(&self, subject: &str) -> PathBuf {
        self.subjects_dir.join(format!("{subject}.json"))
    }

    fn load_subject(&self, subject: &str) -> Result<Option<SubjectMount>, CalibrationError> {
        let path = self.subject_path(subject);
        match std::fs::read(&path) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|source| CalibrationError::ParseSubject { path, source }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(CalibrationError::ReadSubject { path, source }),
        }
    }

    fn save_subject(&self, saved: &SubjectMount) -> Result<(), CalibrationError> {
        let path = self.subject_path(&saved.subject);
        let write = |path: &Path| -> std::io::Result<()> {
            std::fs::create_dir_all(&self.subjects_dir)?;
            let text = serde_json::to_vec_pretty(saved).map_err(std::io::Error::other)?;
            let tmp = path.with_extension("json.tmp");
            std::fs::write(&tmp, text)?;
            std::fs::rename(&tmp, path)
        };
        write(&path).map_err(|source| CalibrationError::WriteSubject { path, source })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // Every update is a whole-field assignment, so a poisoned lock still holds whole
        // state (gaitcast_wire::sync: logged once, then used).
        gaitcast_wire::sync::lock(&self.inner, "calibration")
    }
}

fn leg_cal_mut(state: &mut CalibrationState, leg: Leg) -> &mut LegCalibration {
    match leg {
        Leg::Left => &mut state.left,
        Leg::Right => &mut state.right,
    }
}

fn mean4<'a>(values: impl Iterator<Item = &'a [f64; 4]>) -> [f64; 4] {
    let mut sum = [0.0; 4];
    let mut n = 0.0;
    for v in values {
        for (s, x) in sum.iter_mut().zip(v) {
            *s += x;
        }
        n += 1.0;
    }
    sum.map(|s| if n > 0.0 { s / n } else { 0.0 })
}

/// The state after a saved calibration file could not be read (unreadable or not JSON): empty,
/// with a notice telling the dashboard it was lost; logged once here.
fn lost_calibration(state_file: &std::path::Path, e: &dyn std::fmt::Display) -> CalibrationState {
    tracing::error!(file = %state_file.display(), error = %e, "saved calibration unreadable: it is lost");
    CalibrationState {
        notice: Some(format!(
            "the saved calibration {} could not be read ({e}): tare the shoes and take the mount references again",
            state_file.display()
        )),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::ImuInput;

    fn input(shoe: [f64; 4], angle: f64, tilt: f64) -> [LegInput; 2] {
        moving_input(shoe, angle, tilt, 0.0)
    }

    /// Emulated walking through `observe`: the state gets each leg's IMU axes verdict (the
    /// emulator mounts as the lab convention), and a restored state drops the old verdicts.
    #[test]
    fn observed_walking_gives_each_leg_an_imu_axes_verdict() {
        let (frames, _) = crate::devices_source::emulated_trials_with_raw_axes(0.2, 3, 1.0);
        let cal = Calibration::new(std::env::temp_dir());
        assert!(cal.state().left.imu_axes.is_none());
        for f in &frames {
            cal.observe(&f.legs);
        }
        let state = cal.state();
        for (leg, c) in [("left", &state.left), ("right", &state.right)] {
            let v = c.imu_axes.as_ref().expect("a verdict after 12 s");
            assert!(v.matches_lab, "{leg}: {v:?}");
        }
        let dir = tempfile::tempdir().expect("tmp");
        let file = dir.path().join(STATE_FILE);
        std::fs::write(&file, serde_json::to_vec(&state).expect("json")).expect("write");
        let restored = Calibration::persistent(dir.path().to_path_buf(), file);
        assert!(restored.state().left.imu_axes.is_none());
        assert!(restored.state().right.imu_axes.is_none());
    }

    fn moving_input(shoe: [f64; 4], angle: f64, tilt: f64, vel_dps: f64) -> [LegInput; 2] {
        let leg = LegInput {
            imu: Some(ImuInput {
                angle_deg: angle,
                tilt_frontal_deg: tilt,
                sag_gyro_dps: vel_dps,
                ..Default::default()
            }),
            shoe_raw_counts: Some(shoe),
        };
        [
            leg,
            LegInput {
                imu: None,
                shoe_raw_counts: None,
            },
        ]
    }

    #[test]
    fn tare_averages_the_last_half_second() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cal = Calibration::new(dir.path().join("subjects"));
        for i in 0..200 {
            // Old readings (far from the last 50) must not count.
            let v = if i < 150 {
                250.0
            } else {
                100.0 + (i % 2) as f64 * 10.0
            };
            cal.observe(&input([v, v * 2.0, 0.0, 3.0], 0.0, 0.0));
        }
        let state = cal
            .tare(&tare_req(Some(Leg::Left), false), 5.0)
            .expect("tare");
        assert_eq!(state.left.tare_counts, [105.0, 210.0, 0.0, 3.0]);
        assert_eq!(state.left.tare_taken_ms, Some(5.0));
        assert_eq!(state.right.tare_counts, [0.0; 4]);
        // Both legs: the right has no data, so nothing changes.
        assert!(matches!(
            cal.tare(&tare_req(None, false), 6.0),
            Err(CalibrationError::NotEnoughData { leg: "right", .. })
        ));
        assert_eq!(cal.state().left.tare_taken_ms, Some(5.0));
    }

    fn tare_req(leg: Option<Leg>, override_off_ground: bool) -> TareRequest {
        TareRequest {
            leg,
            override_off_ground,
        }
    }

    #[test]
    fn tare_needs_the_foot_off_the_ground_unless_overridden() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cal = Calibration::new(dir.path().join("subjects"));
        // Walking: the shank swings.
        for i in 0..120 {
            let vel = if i % 20 < 10 { 250.0 } else { -250.0 };
            cal.observe(&moving_input([60.0, 60.0, 300.0, 300.0], 0.0, 0.0, vel));
        }
        let err = cal
            .tare(&tare_req(Some(Leg::Left), false), 1.0)
            .expect_err("walking");
        assert!(
            matches!(err, CalibrationError::NotOffGround { leg: "left", .. }),
            "{err}"
        );
        assert!(err.to_string().contains("moves"), "{err}");
        // Standing still: heel loaded.
        for _ in 0..120 {
            cal.observe(&input([900.0, 200.0, 400.0, 400.0], 0.0, 0.0));
        }
        let err = cal
            .tare(&tare_req(Some(Leg::Left), false), 2.0)
            .expect_err("standing");
        assert!(err.to_string().contains("heel loaded, 900"), "{err}");
        assert_eq!(
            cal.state().left.tare_taken_ms,
            None,
            "refused: nothing stored"
        );
        // The override tares anyway and is recorded.
        let state = cal
            .tare(&tare_req(Some(Leg::Left), true), 3.0)
            .expect("override");
        assert_eq!(state.left.tare_counts, [900.0, 200.0, 400.0, 400.0]);
        assert_eq!(state.overrides.len(), 1);
        assert_eq!(state.overrides[0].action, "tare");
        assert!(
            state.overrides[0].condition.contains("heel loaded"),
            "{:?}",
            state.overrides
        );
        // Foot lifted (laces preload the metatarsals, not the heel): accepted, no override.
        for _ in 0..120 {
            cal.observe(&moving_input([58.0, 78.0, 368.0, 318.0], 0.0, 0.0, 4.0));
        }
        let state = cal
            .tare(&tare_req(Some(Leg::Left), false), 4.0)
            .expect("off the ground");
        assert_eq!(state.left.tare_counts, [58.0, 78.0, 368.0, 318.0]);
        assert_eq!(state.overrides.len(), 1);
    }

    #[test]
    fn mount_needs_the_shank_still_unless_overridden_and_can_be_cleared() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cal = Calibration::new(dir.path().join("subjects"));
        for i in 0..120 {
            let vel = if i % 20 < 10 { 200.0 } else { -200.0 };
            cal.observe(&moving_input([0.0; 4], -25.0, 1.0, vel));
        }
        let mut req = MountRequest {
            leg: Some(Leg::Left),
            subject: Some("s02".into()),
            left_distance_above_ankle_cm: Some(12.0),
            ..Default::default()
        };
        let err = cal.mount(&req, 1.0).expect_err("walking");
        assert!(
            matches!(err, CalibrationError::NotStill { leg: "left", .. }),
            "{err}"
        );
        assert!(err.to_string().contains("200 deg/s"), "{err}");
        assert!(cal.state().left.mount.is_none());
        assert!(
            !dir.path().join("subjects/s02.json").exists(),
            "nothing saved"
        );
        req.override_still = true;
        let state = cal.mount(&req, 2.0).expect("override");
        assert_eq!(
            state.left.mount.as_ref().map(|m| m.angle_offset_deg),
            Some(-25.0)
        );
        assert_eq!(state.overrides.len(), 1);
        assert_eq!(state.overrides[0].action, "mount");
        // Clear the bad reference: session and subject file.
        let cleared = cal
            .clear_mount(&ClearMountRequest {
                leg: Some(Leg::Left),
                subject: Some("s02".into()),
            })
            .expect("clear");
        assert!(cleared.left.mount.is_none());
        let saved: SubjectMount = serde_json::from_slice(
            &std::fs::read(dir.path().join("subjects/s02.json")).expect("subject file"),
        )
        .expect("json");
        assert!(saved.left.is_none(), "{saved:?}");
        // Still now: saved without override.
        for _ in 0..120 {
            cal.observe(&input([0.0; 4], 3.0, 1.0));
        }
        req.override_still = false;
        let state = cal.mount(&req, 3.0).expect("still");
        assert_eq!(state.left.mount.map(|m| m.angle_offset_deg), Some(3.0));
        assert_eq!(state.overrides.len(), 1, "no new override");
    }

    #[test]
    fn mount_saves_and_compares_subject_reference() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cal = Calibration::new(dir.path().join("subjects"));
        for _ in 0..60 {
            cal.observe(&input([0.0; 4], 4.0, -2.0));
        }
        let req = MountRequest {
            leg: Some(Leg::Left),
            subject: Some("s01".into()),
            left_distance_above_ankle_cm: Some(12.5),
            ..Default::default()
        };
        let first = cal.mount(&req, 1.0).expect("mount");
        let left = first.left.mount.expect("left mount");
        assert_eq!(
            (left.angle_offset_deg, left.tilt_reference_deg),
            (4.0, -2.0)
        );
        assert_eq!(first.subject_reference, None, "no earlier session for s01");
        assert!(dir.path().join("subjects/s01.json").is_file());

        let cal2 = Calibration::new(dir.path().join("subjects"));
        for _ in 0..60 {
            cal2.observe(&input([0.0; 4], 1.0, 3.0));
        }
        let second = cal2.mount(&req, 2.0).expect("mount again");
        let prev = second
            .subject_reference
            .expect("saved reference")
            .left
            .expect("left");
        assert_eq!(prev.tilt_reference_deg, -2.0);
        assert_eq!(prev.distance_above_ankle_cm, Some(12.5));
        let bad = MountRequest {
            subject: Some("../x".into()),
            ..req
        };
        assert!(matches!(
            cal2.mount(&bad, 3.0),
            Err(CalibrationError::BadSubject(_))
        ));
    }
}
