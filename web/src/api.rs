//! The JSON API calls the dashboard makes (docs/api.md), as data.
//!
//! Each [`ApiCall`] knows its method, path and body, so a transport can perform it and the
//! app can tell what an answer is for.

use gaitcast_wire::{
    ClearMountRequest, EmulatorRequest, Leg, MountRequest, SessionLabels, TareRequest, TrainRequest,
};

/// HTTP method of a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Get,
    Post,
    Delete,
}

impl Method {
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Get => "GET",
            Method::Post => "POST",
            Method::Delete => "DELETE",
        }
    }
}

/// Download formats of `GET /api/sessions/{id}/download?format=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DownloadFormat {
    Csv,
    Mcap,
    Zip,
}

impl DownloadFormat {
    pub const ALL: [DownloadFormat; 3] = [
        DownloadFormat::Csv,
        DownloadFormat::Mcap,
        DownloadFormat::Zip,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            DownloadFormat::Csv => "csv",
            DownloadFormat::Mcap => "mcap",
            DownloadFormat::Zip => "zip",
        }
    }
}

/// One API request the app can make.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiCall {
    Status,
    Devices,
    ListSessions,
    StartSession(SessionLabels),
    StopSession(String),
    DeleteSession(String),
    /// Fetch a session's CSV to replay it in the live views.
    FetchReplayCsv(String),
    ListModels,
    /// Train a model from these session ids; with `library`, one expert per condition label.
    Train {
        sessions: Vec<String>,
        library: bool,
    },
    ActivateModel(String),
    /// Tare a shoe; `override_guard` tares although the foot is not judged off the ground
    /// (the server logs it).
    Tare {
        leg: Leg,
        override_guard: bool,
    },
    /// Save the IMU mount reference of `leg` for `subject` (distance in cm, as the wire has it);
    /// `override_guard` saves although the shank is not still (the server logs it).
    Mount {
        leg: Leg,
        distance_above_ankle_cm: f64,
        subject: String,
        override_guard: bool,
    },
    /// Forget the mount reference of `leg`, and the subject's saved one when given.
    ClearMount {
        leg: Leg,
        subject: Option<String>,
    },
    /// Current calibration; with a subject, also that subject's saved reference.
    Calibration(Option<String>),
    /// Change the emulated devices (faults), only when the server runs on the emulator.
    Emulator(EmulatorRequest),
    /// Record a user event ("mark event") in the session being recorded.
    MarkEvent {
        label: String,
    },
}

impl ApiCall {
    pub fn method(&self) -> Method {
        match self {
            ApiCall::Status
            | ApiCall::Devices
            | ApiCall::ListSessions
            | ApiCall::FetchReplayCsv(_)
            | ApiCall::ListModels
            | ApiCall::Calibration(_) => Method::Get,
            ApiCall::DeleteSession(_) => Method::Delete,
            ApiCall::StartSession(_)
            | ApiCall::StopSession(_)
            | ApiCall::Train { .. }
            | ApiCall::ActivateModel(_)
            | ApiCall::Tare { .. }
            | ApiCall::Mount { .. }
            | ApiCall::ClearMount { .. }
            | ApiCall::MarkEvent { .. }
            | ApiCall::Emulator(_) => Method::Post,
        }
    }

    /// Path and query, relative to the server root.
    pub fn path(&self) -> String {
        match self {
            ApiCall::Status => "/api/status".into(),
            ApiCall::Devices => "/api/devices".into(),
            ApiCall::ListSessions | ApiCall::StartSession(_) => "/api/sessions".into(),
            ApiCall::StopSession(id) => format!("/api/sessions/{}/stop", encode(id)),
            ApiCall::DeleteSession(id) => format!("/api/sessions/{}", encode(id)),
            ApiCall::FetchReplayCsv(id) => download_path(id, DownloadFormat::Csv),
            ApiCall::ListModels | ApiCall::Train { .. } => "/api/models".into(),
            ApiCall::ActivateModel(id) => format!("/api/models/{}/activate", encode(id)),
            ApiCall::Tare { .. } => "/api/calibration/tare".into(),
            ApiCall::Mount { .. } => "/api/calibration/mount".into(),
            ApiCall::ClearMount { .. } => "/api/calibration/mount/clear".into(),
            ApiCall::Emulator(_) => "/api/emulator".into(),
            ApiCall::MarkEvent { .. } => "/api/events".into(),
            ApiCall::Calibration(None) => "/api/calibration".into(),
            ApiCall::Calibration(Some(subject)) => {
                format!("/api/calibration?subject={}", encode(subject))
            }
        }
    }

    /// JSON body, for POSTs that carry one.
    // `..Default::default()` keeps this compiling when the wire types gain optional fields
    // (they are extended additively).
    #[allow(clippy::needless_update)]
    pub fn body(&self) -> Option<String> {
        let text = match self {
            ApiCall::StartSession(labels) => serde_json::to_string(labels),
            ApiCall::Train { sessions, library } => serde_json::to_string(&TrainRequest {
                sessions: sessions.clone(),
                activate: Some(true),
                library: Some(*library),
                ..Default::default()
            }),
            ApiCall::Emulator(request) => serde_json::to_string(request),
            ApiCall::MarkEvent { label } => {
                serde_json::to_string(&serde_json::json!({ "label": label }))
            }
            ApiCall::Tare {
                leg,
                override_guard,
            } => serde_json::to_string(&TareRequest {
                leg: Some(*leg),
                override_off_ground: *override_guard,
                ..Default::default()
            }),
            ApiCall::ClearMount { leg, subject } => serde_json::to_string(&ClearMountRequest {
                leg: Some(*leg),
                subject: subject.clone(),
                ..Default::default()
            }),
            ApiCall::Mount {
                leg,
                distance_above_ankle_cm,
                subject,
                override_guard,
            } => {
                let distance = Some(*distance_above_ankle_cm);
                serde_json::to_string(&MountRequest {
                    leg: Some(*leg),
                    subject: Some(subject.clone()),
                    left_distance_above_ankle_cm: distance.filter(|_| *leg == Leg::Left),
                    right_distance_above_ankle_cm: distance.filter(|_| *leg == Leg::Right),
                    override_still: *override_guard,
                    ..Default::default()
                })
            }
            _ => return None,
        };
        text.ok()
    }

    /// A few words for the activity log and error messages.
    pub fn describe(&self) -> String {
        format!("{} {}", self.method().as_str(), self.path())
    }
}

/// `GET /api/sessions/{id}/download?format=...`
pub fn download_path(id: &str, format: DownloadFormat) -> String {
    format!(
        "/api/sessions/{}/download?format={}",
        encode(id),
        format.as_str()
    )
}

/// Percent-encodes a path segment (session and model ids are `[A-Za-z0-9_.-]`, but a stray
/// character must not change the route).
fn encode(segment: &str) -> String {
    let mut out = String::with_capacity(segment.len());
    for byte in segment.bytes() {
        if byte.is_ascii_alphanumeric() || matches!(byte, b'_' | b'.' | b'-') {
            out.push(byte as char);
        } else {
            out.push_str(&format!("%{byte:02X}"));
        }
    }
    out
}

/// The message of an API error body (`{"error": "..."}`), or the body itself.
pub fn error_message(status: u16, body: &str) -> String {
    let detail = serde_json::from_str::<gaitcast_wire::ApiError>(body)
        .map(|e| e.error)
        .unwrap_or_else(|_| body.chars().take(200).collect());
    format!("HTTP {status}: {detail}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tare_posts_the_leg() {
        let call = ApiCall::Tare {
            leg: Leg::Right,
            override_guard: false,
        };
        assert_eq!(call.method(), Method::Post);
        assert_eq!(call.path(), "/api/calibration/tare");
        let body: serde_json::Value =
            serde_json::from_str(&call.body().unwrap_or_default()).unwrap();
        assert_eq!(body["leg"], "right");
        assert_eq!(body["override_off_ground"], false);
        let clear = ApiCall::ClearMount {
            leg: Leg::Left,
            subject: Some("s01".into()),
        };
        assert_eq!(clear.path(), "/api/calibration/mount/clear");
        let body: ClearMountRequest =
            serde_json::from_str(&clear.body().unwrap_or_default()).unwrap();
        assert_eq!(
            (body.leg, body.subject.as_deref()),
            (Some(Leg::Left), Some("s01"))
        );
    }

    #[test]
    fn mount_sends_the_leg_distance_in_cm() {
        let call = ApiCall::Mount {
            leg: Leg::Left,
            distance_above_ankle_cm: 14.5,
            subject: "s01".into(),
            override_guard: true,
        };
        let body: MountRequest = serde_json::from_str(&call.body().unwrap_or_default()).unwrap();
        assert!(body.override_still);
        assert_eq!(body.left_distance_above_ankle_cm, Some(14.5));
        assert_eq!(body.right_distance_above_ankle_cm, None);
        assert_eq!(body.subject.as_deref(), Some("s01"));
        assert_eq!(
            ApiCall::Calibration(Some("s 1".into())).path(),
            "/api/calibration?subject=s%201"
        );
    }

    #[test]
    fn ids_are_encoded_in_paths() {
        assert_eq!(
            ApiCall::StopSession("a b/../c".into()).path(),
            "/api/sessions/a%20b%2F..%2Fc/stop"
        );
        assert_eq!(
            download_path("s1", DownloadFormat::Mcap),
            "/api/sessions/s1/download?format=mcap"
        );
    }

    #[test]
    fn error_body_is_unwrapped() {
        assert_eq!(
            error_message(404, r#"{"error":"no session x"}"#),
            "HTTP 404: no session x"
        );
        assert_eq!(error_message(500, "boom"), "HTTP 500: boom");
    }
}
