//! One live samples row from a wire [`Frame`], in the column order of
//! [`gaitcast_wire::channels::live_columns`].
//!
//! What the wire frame does not carry is added here: the raw IMU axes (given by the caller),
//! the forecast aligned to the time it is for (kept from the frame `horizon_frames` earlier)
//! and toe-off (the frame where the foot leaves the ground).

use std::collections::VecDeque;

use gaitcast_wire::channels::{leg_channels, Quantity};
use gaitcast_wire::{Estimate, Frame, LegFrame};

/// Raw IMU axes of one leg in one frame (sensor axes, docs/protocol.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuAxes {
    pub gyro_dps: [f64; 3],
    pub acc_ms2: [f64; 3],
}

/// Builds live rows; keeps the recent forecasts (to align them) and the off-ground state.
#[derive(Debug, Clone)]
pub struct RowBuilder {
    horizon_frames: u64,
    /// Per leg, `(seq, forecast made at seq)`, oldest first, at most `horizon_frames + 1`.
    past_ahead: [VecDeque<(u64, [Option<Estimate>; 4])>; 2],
    /// Per leg, whether the foot was off the ground at the last frame with shoe data.
    was_off_ground: [Option<bool>; 2],
}

impl RowBuilder {
    /// `horizon_ms`: the forecast horizon of the frames' `predicted_ahead`; the aligned
    /// forecast of frame `seq` is the one made at `seq - round(horizon_ms * rate / 1000)`.
    pub fn new(horizon_ms: f64, frame_rate_hz: f64) -> Self {
        let frames = (horizon_ms * frame_rate_hz / 1000.0).round();
        let horizon_frames = if frames.is_finite() && frames > 0.0 {
            frames as u64
        } else {
            0
        };
        Self {
            horizon_frames,
            past_ahead: [VecDeque::new(), VecDeque::new()],
            was_off_ground: [None; 2],
        }
    }

    /// The horizon in frames that aligns the forecasts.
    pub fn horizon_frames(&self) -> u64 {
        self.horizon_frames
    }

    /// Fills `out` with the numeric cells of one row: `t_s` (from `started_ms`), `seq`, then
    /// each leg's channels. The text columns (`condition`, `event`) follow; the caller adds
    /// them. `imu` is `[left, right]`; `None` = gap.
    pub fn fill(
        &mut self,
        frame: &Frame,
        imu: [Option<ImuAxes>; 2],
        started_ms: f64,
        out: &mut Vec<Option<f64>>,
    ) {
        out.clear();
        out.push(Some((frame.t_ms - started_ms) / 1000.0));
        out.push(Some(frame.seq as f64));
        for (k, leg) in [&frame.left, &frame.right].into_iter().enumerate() {
            let aligned = self.aligned(k, frame.seq, leg);
            let toe_off = self.toe_off(k, leg);
            for c in leg_channels() {
                let axes = imu[k];
                let v = match c.quantity {
                    Quantity::GyroY => axes.map(|a| a.gyro_dps[1]),
                    Quantity::GyroZ => axes.map(|a| a.gyro_dps[2]),
                    Quantity::AccX => axes.map(|a| a.acc_ms2[0]),
                    Quantity::AccY => axes.map(|a| a.acc_ms2[1]),
                    Quantity::AccZ => axes.map(|a| a.acc_ms2[2]),
                    Quantity::AheadAligned(i) => aligned[i].map(|e| e.mean),
                    Quantity::AheadAlignedSd(i) => aligned[i].map(|e| e.sd),
                    Quantity::ToeOff => toe_off,
                    q => leg.value(q),
                };
                out.push(v);
            }
        }
    }

    /// The forecast made `horizon_frames` before `seq` (none if that frame was lost).
    fn aligned(&mut self, k: usize, seq: u64, leg: &LegFrame) -> [Option<Estimate>; 4] {
        let past = &mut self.past_ahead[k];
        past.push_back((seq, leg.predicted_ahead));
        let Some(target) = seq.checked_sub(self.horizon_frames) else {
            return [None; 4];
        };
        while past.front().is_some_and(|(s, _)| *s < target) {
            past.pop_front();
        }
        match past.front() {
            Some((s, ahead)) if *s == target => *ahead,
            _ => [None; 4],
        }
    }

    /// 1 on the first frame with the foot off the ground after a frame on it; gap without
    /// shoe data.
    fn toe_off(&mut self, k: usize, leg: &LegFrame) -> Option<f64> {
        leg.force_counts[0]?;
        let now = leg.foot_off_ground;
        let before = self.was_off_ground[k].replace(now);
        Some(if before == Some(false) && now {
            1.0
        } else {
            0.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::channels::live_columns;

    fn frame(seq: u64, ahead: f64, off: bool) -> Frame {
        let mut f = Frame {
            seq,
            t_ms: 1000.0 + seq as f64 * 10.0,
            ..Default::default()
        };
        f.left.predicted_ahead[1] = Some(Estimate {
            mean: ahead,
            sd: 1.0,
        });
        f.left.force_counts = [Some(if off { 0.0 } else { 500.0 }); 4];
        f.left.foot_off_ground = off;
        f
    }

    #[test]
    fn forecast_is_aligned_to_the_frame_it_is_for_and_toe_off_marks_lift() {
        let cols = live_columns();
        let at = |name: &str| cols.iter().position(|c| c == name).expect(name);
        let mut b = RowBuilder::new(100.0, 100.0);
        assert_eq!(b.horizon_frames(), 10);
        let mut out = Vec::new();
        let mut aligned = Vec::new();
        let mut toe_offs = Vec::new();
        for seq in 0..30u64 {
            if seq == 12 {
                continue; // a lost frame
            }
            let off = (15..20).contains(&seq);
            b.fill(
                &frame(seq, seq as f64 * 100.0, off),
                [None; 2],
                1000.0,
                &mut out,
            );
            assert_eq!(
                out.len(),
                cols.len() - 2,
                "numeric cells then condition, event"
            );
            assert_eq!(out[at("t_s")], Some(seq as f64 * 0.01));
            aligned.push((seq, out[at("left_toe_ahead_aligned_counts")]));
            toe_offs.push((seq, out[at("left_toe_off")]));
            assert_eq!(out[at("left_toe_ahead_counts")], Some(seq as f64 * 100.0));
            assert_eq!(out[at("right_toe_off")], None, "no shoe = gap");
        }
        for (seq, v) in aligned {
            let expected = match seq {
                0..=9 | 22 => None, // before the first forecast; made at the lost frame 12
                s => Some((s - 10) as f64 * 100.0),
            };
            assert_eq!(v, expected, "seq {seq}");
        }
        let lifts: Vec<u64> = toe_offs
            .iter()
            .filter(|(_, v)| *v == Some(1.0))
            .map(|(s, _)| *s)
            .collect();
        assert_eq!(lifts, vec![15]);
    }
}
