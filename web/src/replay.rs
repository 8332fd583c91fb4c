//! Client-side replay of a recorded session (docs/recording-format.md, `samples.csv`) into the
//! live views, with pause, seek and speed (0.25-4x).

use std::collections::HashMap;

use gaitcast_wire::channels::{column_name, format1_name, leg_channels, Quantity};
use gaitcast_wire::{Frame, Leg, LegFrame};

/// Why a CSV could not be replayed.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayError {
    Empty,
    MissingColumn(&'static str),
    BadNumber {
        line: usize,
        column: String,
        text: String,
    },
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReplayError::Empty => write!(f, "samples.csv is empty (no header line)"),
            ReplayError::MissingColumn(c) => write!(f, "samples.csv has no `{c}` column"),
            ReplayError::BadNumber { line, column, text } => {
                write!(
                    f,
                    "samples.csv line {line}, column `{column}`: `{text}` is not a number"
                )
            }
        }
    }
}

/// Parses `samples.csv` text into frames. `t_ms` of each frame is `t_s * 1000` (session
/// time, not wall time); the replay player rebases it.
pub fn parse_samples_csv(text: &str) -> Result<Vec<Frame>, ReplayError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or(ReplayError::Empty)?;
    let columns: HashMap<&str, usize> = header
        .split(',')
        .map(str::trim)
        .enumerate()
        .map(|(i, c)| (c, i))
        .collect();
    if !columns.contains_key("t_s") {
        return Err(ReplayError::MissingColumn("t_s"));
    }
    let plan = ColumnPlan::new(&columns);
    let mut frames = Vec::new();
    for (index, line) in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let row = Row {
            cells: &cells,
            columns: &columns,
            line: index + 1,
        };
        frames.push(row_frame(&row, &plan, frames.len() as u64)?);
    }
    Ok(frames)
}

/// Which column holds each vocabulary channel of each leg (`gaitcast_wire::channels`), found
/// once from the header; format 1 sessions' older names are accepted.
struct ColumnPlan {
    /// `[left, right]`: (quantity, column name) of the channels present.
    legs: [Vec<(Quantity, String)>; 2],
}

impl ColumnPlan {
    fn new(columns: &HashMap<&str, usize>) -> Self {
        let leg = |leg: Leg| {
            leg_channels()
                .iter()
                .filter_map(|c| {
                    let name = column_name(leg, &c.name);
                    if columns.contains_key(name.as_str()) {
                        return Some((c.quantity, name));
                    }
                    let old = column_name(leg, format1_name(&c.name)?);
                    columns
                        .contains_key(old.as_str())
                        .then_some((c.quantity, old))
                })
                .collect()
        };
        Self {
            legs: [leg(Leg::Left), leg(Leg::Right)],
        }
    }
}

struct Row<'a> {
    cells: &'a [&'a str],
    columns: &'a HashMap<&'a str, usize>,
    line: usize,
}

impl Row<'_> {
    /// The number in `column`; `None` when the column is absent or the cell empty (a gap).
    fn get(&self, column: &str) -> Result<Option<f64>, ReplayError> {
        let Some(&i) = self.columns.get(column) else {
            return Ok(None);
        };
        let text = self.cells.get(i).map_or("", |c| c.trim());
        if text.is_empty() {
            return Ok(None);
        }
        text.parse::<f64>()
            .map(Some)
            .map_err(|_| ReplayError::BadNumber {
                line: self.line,
                column: column.to_string(),
                text: text.to_string(),
            })
    }
}

fn row_frame(row: &Row<'_>, plan: &ColumnPlan, index: u64) -> Result<Frame, ReplayError> {
    let t_s = row
        .get("t_s")?
        .unwrap_or(index as f64 / gaitcast_wire::FRAME_RATE_HZ);
    let seq = row.get("seq")?.map_or(index, |s| s.max(0.0) as u64);
    Ok(Frame {
        seq,
        t_ms: t_s * 1000.0,
        left: leg_frame(row, &plan.legs[0])?,
        right: leg_frame(row, &plan.legs[1])?,
        horizon_ms: 0.0,
        sent_ms: 0.0,
    })
}

fn leg_frame(row: &Row<'_>, channels: &[(Quantity, String)]) -> Result<LegFrame, ReplayError> {
    let mut out = LegFrame::default();
    for (q, column) in channels {
        out.set_value(*q, row.get(column)?);
    }
    // A mean without its sd (or the reverse) is no estimate.
    for e in out
        .predicted_now
        .iter_mut()
        .chain(out.predicted_ahead.iter_mut())
    {
        if e.is_some_and(|x| !(x.mean.is_finite() && x.sd.is_finite())) {
            *e = None;
        }
    }
    Ok(out)
}

/// Slowest and fastest replay speeds.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.25..=4.0;
/// Speeds offered as buttons.
pub const SPEEDS: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// Plays parsed frames at `speed` (0.25-4x of session time), with pause and seek. Each call
/// to [`ReplayPlayer::due`] returns the frames whose session time has come, with `t_ms`
/// rebased onto the browser time at which the replay started (so plots read session time).
#[derive(Debug, Clone)]
pub struct ReplayPlayer {
    pub session_id: String,
    frames: Vec<Frame>,
    next: usize,
    /// Browser time (ms) the replay started; rebased frame times count from it.
    started_ms: f64,
    first_t_ms: f64,
    /// Session time played so far (ms from the first frame).
    position_ms: f64,
    /// Browser time of the previous [`ReplayPlayer::due`].
    last_now_ms: f64,
    pub speed: f64,
    pub paused: bool,
}

impl ReplayPlayer {
    pub fn new(session_id: String, frames: Vec<Frame>, now_ms: f64) -> Self {
        let first_t_ms = frames.first().map_or(0.0, |f| f.t_ms);
        Self {
            session_id,
            frames,
            next: 0,
            started_ms: now_ms,
            first_t_ms,
            position_ms: 0.0,
            last_now_ms: now_ms,
            speed: 1.0,
            paused: false,
        }
    }

    fn rebased(&self, i: usize) -> Option<Frame> {
        let mut frame = self.frames.get(i)?.clone();
        frame.t_ms = self.started_ms + (frame.t_ms - self.first_t_ms);
        Some(frame)
    }

    /// Sets the speed, clamped to [`SPEED_RANGE`].
    pub fn set_speed(&mut self, speed: f64) {
        if speed.is_finite() {
            self.speed = speed.clamp(*SPEED_RANGE.start(), *SPEED_RANGE.end());
        }
    }

    /// Frames due at browser time `now_ms`, in order (none while paused).
    pub fn due(&mut self, now_ms: f64) -> Vec<Frame> {
        if !self.paused {
            self.position_ms += (now_ms - self.last_now_ms).max(0.0) * self.speed;
        }
        self.last_now_ms = now_ms;
        let mut out = Vec::new();
        while let Some(frame) = self.frames.get(self.next) {
            if frame.t_ms - self.first_t_ms > self.position_ms {
                break;
            }
            out.extend(self.rebased(self.next));
            self.next += 1;
        }
        out
    }

    /// Jumps to `position_secs` of session time (clamped to the session) and returns the
    /// frames of the `history_secs` before it, rebased, to refill the plots.
    pub fn seek(&mut self, position_secs: f64, history_secs: f64) -> Vec<Frame> {
        let (_, total) = self.progress_secs();
        let position_ms = (position_secs.clamp(0.0, total)) * 1000.0;
        self.position_ms = position_ms;
        self.next = self
            .frames
            .partition_point(|f| f.t_ms - self.first_t_ms <= position_ms);
        let from_ms = position_ms - history_secs * 1000.0;
        let first = self
            .frames
            .partition_point(|f| f.t_ms - self.first_t_ms < from_ms);
        (first..self.next).filter_map(|i| self.rebased(i)).collect()
    }

    pub fn finished(&self) -> bool {
        self.next >= self.frames.len()
    }

    /// (played, total) in seconds of session time.
    pub fn progress_secs(&self) -> (f64, f64) {
        let total = self
            .frames
            .last()
            .map_or(0.0, |f| (f.t_ms - self.first_t_ms) / 1000.0);
        ((self.position_ms / 1000.0).min(total), total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use gaitcast_wire::Estimate;

    const CSV: &str = "t_s,seq,left_shank_angle_deg,left_heel_counts,left_heel_pred_counts,left_heel_pred_sd_counts,right_phase\n\
0.00,0,10.5,100,,,0.25\n\
0.01,1,,200,190,5,0.26\n\
0.02,3,11.0,300,280,6,\n";

    #[test]
    fn parses_columns_by_name_and_keeps_gaps() {
        let frames = parse_samples_csv(CSV).expect("parse");
        assert_eq!(frames.len(), 3);
        assert_eq!(frames[1].left.tibia_angle_deg, None, "empty cell is a gap");
        assert_eq!(frames[2].seq, 3);
        assert_eq!(
            frames[1].left.predicted_now[0],
            Some(Estimate {
                mean: 190.0,
                sd: 5.0
            })
        );
        assert_eq!(frames[0].left.predicted_now[0], None);
        assert_eq!(frames[0].right.phase, Some(0.25));
        assert_eq!(frames[2].t_ms, 20.0);
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let err = parse_samples_csv("t_s,left_heel_counts\n0.0,12x\n").unwrap_err();
        assert_eq!(
            err,
            ReplayError::BadNumber {
                line: 2,
                column: "left_heel_counts".into(),
                text: "12x".into()
            }
        );
        assert!(matches!(
            parse_samples_csv("a,b\n1,2\n"),
            Err(ReplayError::MissingColumn("t_s"))
        ));
    }

    #[test]
    fn player_releases_frames_at_real_time() {
        let frames = parse_samples_csv(CSV).expect("parse");
        let mut player = ReplayPlayer::new("s".into(), frames, 1000.0);
        assert_eq!(player.due(1000.0).len(), 1);
        assert_eq!(player.due(1005.0).len(), 0);
        let later = player.due(1020.0);
        assert_eq!(later.len(), 2);
        assert_eq!(later[1].t_ms, 1020.0, "rebased onto browser time");
        assert!(player.finished());
    }

    #[test]
    fn player_pauses_changes_speed_and_seeks() {
        let frames: Vec<Frame> = (0..1000)
            .map(|i| Frame {
                seq: i,
                t_ms: 5_000.0 + i as f64 * 10.0,
                ..Default::default()
            })
            .collect();
        let mut player = ReplayPlayer::new("s".into(), frames, 0.0);
        assert_eq!(player.due(0.0).len(), 1);
        assert_eq!(player.due(100.0).len(), 10, "1x: 100 ms");
        player.set_speed(4.0);
        assert_eq!(
            player.due(200.0).len(),
            40,
            "4x: 400 ms of session in 100 ms"
        );
        player.set_speed(9.0);
        assert_eq!(player.speed, 4.0, "clamped");
        player.set_speed(0.25);
        assert_eq!(player.due(600.0).len(), 10, "0.25x");
        player.paused = true;
        assert!(
            player.due(5_000.0).is_empty(),
            "paused: the clock stands still"
        );
        assert_eq!(player.progress_secs().0, 0.6);
        player.paused = false;
        let history = player.seek(8.0, 2.0);
        assert_eq!(history.len(), 201, "6.0 s .. 8.0 s");
        assert_eq!(history.last().map(|f| f.t_ms), Some(8_000.0), "rebased");
        assert_eq!(player.progress_secs(), (8.0, 9.99));
        player.set_speed(1.0);
        assert_eq!(player.due(5_010.0).len(), 1);
        player.seek(100.0, 1.0);
        assert!(player.finished());
    }
}
