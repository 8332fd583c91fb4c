//! What `GET /api/calibration` (gaitcast_wire::CalibrationState) tells the fitting and
//! lacing views.

use gaitcast_wire::Leg;
use gaitcast_wire::{
    CalibrationOverride, CalibrationState, ImuAxesCheck, LegCalibration, MountReference,
};

/// Both legs' calibration as the views use it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Calibration {
    pub state: CalibrationState,
}

impl Calibration {
    pub fn from_state(state: CalibrationState) -> Self {
        Self { state }
    }

    fn leg(&self, leg: Leg) -> &LegCalibration {
        match leg {
            Leg::Left => &self.state.left,
            Leg::Right => &self.state.right,
        }
    }

    /// Tare offsets (counts, SHOE_SENSORS order) if a tare was ever taken.
    pub fn tare(&self, leg: Leg) -> Option<[f64; 4]> {
        let leg = self.leg(leg);
        leg.tare_taken_ms.map(|_| leg.tare_counts)
    }

    /// The server's latest check of this IMU's axes against the lab convention.
    pub fn imu_axes(&self, leg: Leg) -> Option<&ImuAxesCheck> {
        self.leg(leg).imu_axes.as_ref()
    }

    /// This session's mount reference (the one subtracted from the live angle).
    pub fn session_mount(&self, leg: Leg) -> Option<&MountReference> {
        self.leg(leg).mount.as_ref()
    }

    /// The override under which this session's mount of `leg` was saved, if it was.
    pub fn mount_override(&self, leg: Leg) -> Option<&CalibrationOverride> {
        let taken_ms = self.session_mount(leg)?.taken_ms;
        self.state
            .overrides
            .iter()
            .rev()
            .find(|o| o.action == "mount" && o.leg == leg && o.taken_ms == taken_ms)
    }

    /// The override under which the current tare of `leg` was taken, if it was.
    pub fn tare_override(&self, leg: Leg) -> Option<&CalibrationOverride> {
        let taken_ms = self.leg(leg).tare_taken_ms?;
        self.state
            .overrides
            .iter()
            .rev()
            .find(|o| o.action == "tare" && o.leg == leg && o.taken_ms == taken_ms)
    }

    /// The reference the live mount is compared with: the subject's saved reference from an
    /// earlier session when the server returned one, else this session's mount reference.
    /// Returns the reference and whose it is (subject id, or `None` = this session).
    pub fn mount_reference(&self, leg: Leg) -> Option<(&MountReference, Option<&str>)> {
        let saved = self.state.subject_reference.as_ref().and_then(|s| {
            let reference = match leg {
                Leg::Left => s.left.as_ref(),
                Leg::Right => s.right.as_ref(),
            };
            reference.map(|r| (r, Some(s.subject.as_str())))
        });
        saved.or_else(|| self.leg(leg).mount.as_ref().map(|r| (r, None)))
    }
}

pub fn leg_index(leg: Leg) -> usize {
    match leg {
        Leg::Left => 0,
        Leg::Right => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::SubjectMount;

    fn reference(tilt: f64) -> MountReference {
        MountReference {
            angle_offset_deg: 0.0,
            tilt_reference_deg: tilt,
            distance_above_ankle_cm: Some(14.0),
            taken_ms: 1.0,
        }
    }

    #[test]
    fn subject_reference_wins_over_the_session_mount() {
        let mut state = CalibrationState::default();
        state.left.mount = Some(reference(1.0));
        let calibration = Calibration::from_state(state.clone());
        let (r, who) = calibration
            .mount_reference(Leg::Left)
            .expect("session mount");
        assert_eq!((r.tilt_reference_deg, who), (1.0, None));
        state.subject_reference = Some(SubjectMount {
            subject: "s01".into(),
            left: Some(reference(4.0)),
            right: None,
        });
        let calibration = Calibration::from_state(state);
        let (r, who) = calibration.mount_reference(Leg::Left).expect("saved mount");
        assert_eq!((r.tilt_reference_deg, who), (4.0, Some("s01")));
        assert!(calibration.mount_reference(Leg::Right).is_none());
    }

    #[test]
    fn tare_only_when_taken() {
        let mut state = CalibrationState::default();
        state.right.tare_counts = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(
            Calibration::from_state(state.clone()).tare(Leg::Right),
            None
        );
        state.right.tare_taken_ms = Some(5.0);
        assert_eq!(
            Calibration::from_state(state).tare(Leg::Right),
            Some([1.0, 2.0, 3.0, 4.0])
        );
    }
}
