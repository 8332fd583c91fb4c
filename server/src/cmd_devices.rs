//! `gaitcast devices`: list serial ports (Bluetooth rfcomm included) and identify the gaitcast
//! devices that answer (docs/protocol.md).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use gaitcast_devices::config::{DevicesConfig, DEFAULT_BAUD};
use gaitcast_devices::probe::probe_port;

#[derive(clap::Args)]
pub struct Args {
    /// How long to listen on each port for a hello or sample frame (ms).
    #[arg(long, default_value_t = 1500)]
    pub listen_ms: u64,
    /// Baud rate for probing listed ports.
    #[arg(long, default_value_t = DEFAULT_BAUD)]
    pub baud: u32,
    /// Only list the ports, do not open them.
    #[arg(long)]
    pub no_probe: bool,
    /// Also check a devices file and probe its ports (ptys are not listed by the system).
    #[arg(long)]
    pub devices: Option<PathBuf>,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            listen_ms: 1500,
            baud: DEFAULT_BAUD,
            no_probe: false,
            devices: None,
        }
    }
}

fn port_kind(t: &serialport::SerialPortType) -> String {
    match t {
        serialport::SerialPortType::UsbPort(u) => format!(
            "usb {:04x}:{:04x}{}",
            u.vid,
            u.pid,
            u.product
                .as_ref()
                .map_or(String::new(), |p| format!(" {p}"))
        ),
        serialport::SerialPortType::BluetoothPort => "bluetooth".into(),
        serialport::SerialPortType::PciPort => "pci".into(),
        serialport::SerialPortType::Unknown => "unknown".into(),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let listen = Duration::from_millis(args.listen_ms);
    let ports = serialport::available_ports().context("cannot list serial ports")?;
    if ports.is_empty() {
        println!("no serial ports found");
    }
    for p in &ports {
        let kind = port_kind(&p.port_type);
        if args.no_probe {
            println!("{}  [{kind}]", p.port_name);
        } else {
            let report = probe_port(&p.port_name, args.baud, listen);
            println!("{}  [{kind}]  {}", p.port_name, report.describe());
        }
    }
    if let Some(path) = &args.devices {
        let cfg = DevicesConfig::load(path)?;
        println!(
            "devices file {}: {} device(s), ok",
            path.display(),
            cfg.device.len()
        );
        for d in &cfg.device {
            let what = if args.no_probe {
                String::new()
            } else {
                probe_port(&d.port, d.baud, listen).describe()
            };
            println!(
                "  {:<10} {}  ({:?}, {} baud)  {what}",
                d.role.as_str(),
                d.port,
                d.format,
                d.baud
            );
        }
    }
    Ok(())
}
