//! The devices file (TOML): which serial port is which device, in which format.
//!
//! ```toml
//! [[device]]
//! role = "left_imu"          # left_imu | right_imu | left_shoe | right_shoe
//! port = "/dev/rfcomm0"
//! baud = 115200              # default 115200
//! format = "binary"          # binary (docs/protocol.md) | text
//!
//! [[device]]
//! role = "left_shoe"
//! port = "/dev/ttyUSB0"
//! format = "text"
//! text = { columns = ["millis", "heel", "toe", "met_inner", "met_outer"] }
//! ```

use std::path::Path;

use gaitcast_wire::DeviceRole;

use crate::protocol::DeviceKind;
use crate::text::{TextFormat, TextLineDecoder};

/// Default baud rate of the gaitcast devices (thesis section 3.1/3.2: 115200 baud Bluetooth serial).
pub const DEFAULT_BAUD: u32 = 115_200;

/// Wire format of one device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WireFormat {
    #[default]
    Binary,
    Text,
}

/// One `[[device]]` entry.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceConfig {
    pub role: DeviceRole,
    pub port: String,
    #[serde(default = "default_baud")]
    pub baud: u32,
    #[serde(default)]
    pub format: WireFormat,
    /// Text settings; only with `format = "text"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<TextFormat>,
}

fn default_baud() -> u32 {
    DEFAULT_BAUD
}

/// The whole devices file.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DevicesConfig {
    #[serde(default)]
    pub device: Vec<DeviceConfig>,
}

/// What is wrong with a devices file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read devices file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("devices file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("devices file {path}: role {role} is configured twice")]
    DuplicateRole { path: String, role: &'static str },
    #[error("devices file {path}: port {port} is configured twice")]
    DuplicatePort { path: String, port: String },
    #[error("devices file {path}: device {role}: {message}")]
    Device {
        path: String,
        role: &'static str,
        message: String,
    },
}

impl DevicesConfig {
    /// Read and check a devices file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: p.clone(),
            source,
        })?;
        Self::parse(&text, &p)
    }

    /// Parse and check devices TOML; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: DevicesConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.check(origin)?;
        Ok(cfg)
    }

    /// Check roles and ports are unique and text layouts are complete.
    pub fn check(&self, origin: &str) -> Result<(), ConfigError> {
        for (i, d) in self.device.iter().enumerate() {
            let dev_err = |message: String| ConfigError::Device {
                path: origin.to_string(),
                role: d.role.as_str(),
                message,
            };
            if self.device[..i].iter().any(|o| o.role == d.role) {
                return Err(ConfigError::DuplicateRole {
                    path: origin.to_string(),
                    role: d.role.as_str(),
                });
            }
            if self.device[..i].iter().any(|o| o.port == d.port) {
                return Err(ConfigError::DuplicatePort {
                    path: origin.to_string(),
                    port: d.port.clone(),
                });
            }
            if d.port.trim().is_empty() {
                return Err(dev_err("empty port".into()));
            }
            if d.baud == 0 {
                return Err(dev_err("baud must be positive".into()));
            }
            match (d.format, &d.text) {
                (WireFormat::Binary, Some(_)) => {
                    return Err(dev_err("`text` settings given but format is binary".into()))
                }
                (WireFormat::Text, t) => {
                    let fmt = t.clone().unwrap_or_default();
                    TextLineDecoder::new(DeviceKind::of_role(d.role), &fmt)
                        .map_err(|e| dev_err(e.to_string()))?;
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The TOML text of this configuration.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(self).map_err(|e| ConfigError::Parse {
            path: "<generated>".into(),
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_example() {
        let text = r#"
[[device]]
role = "left_imu"
port = "/dev/rfcomm0"
format = "binary"

[[device]]
role = "left_shoe"
port = "/dev/ttyUSB0"
format = "text"
text = { columns = ["millis", "heel", "toe", "met_inner", "met_outer"] }
"#;
        let cfg = DevicesConfig::parse(text, "t.toml").expect("parse");
        assert_eq!(cfg.device.len(), 2);
        assert_eq!(cfg.device[0].baud, DEFAULT_BAUD);
        assert_eq!(cfg.device[1].format, WireFormat::Text);
        let back = DevicesConfig::parse(&cfg.to_toml().expect("toml"), "back").expect("reparse");
        assert_eq!(back, cfg);
    }

    #[test]
    fn errors_name_the_file_and_the_problem() {
        let dup =
            "[[device]]\nrole='left_imu'\nport='/a'\n[[device]]\nrole='left_imu'\nport='/b'\n";
        let e = DevicesConfig::parse(dup, "lab.toml").expect_err("duplicate");
        assert!(
            e.to_string().contains("lab.toml") && e.to_string().contains("left_imu"),
            "{e}"
        );
        let bad_role = "[[device]]\nrole='left_knee'\nport='/a'\n";
        let e = DevicesConfig::parse(bad_role, "lab.toml").expect_err("role");
        assert!(
            e.to_string().contains("line 2"),
            "toml error carries the line: {e}"
        );
        let missing = "[[device]]\nrole='right_shoe'\nport='/a'\nformat='text'\ntext={columns=['heel','toe']}\n";
        let e = DevicesConfig::parse(missing, "lab.toml").expect_err("columns");
        assert!(e.to_string().contains("met_inner"), "{e}");
    }
}
