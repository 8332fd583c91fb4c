//! A gaitcast server in a process of its own, for tests that kill it without warning
//! (`kill -9`): synthetic gait source, no model, an ephemeral loopback port, recordings in the
//! folder given as the first argument. Prints `listening <addr>` once it listens, then runs
//! until it is killed or its standard input closes.

use std::io::Read;

use gaitcast::{RunningServer, ServeConfig, SourceSpec};
use gaitcast_tests::{SyntheticGait, SyntheticSource};

fn main() -> std::process::ExitCode {
    let Some(dir) = std::env::args().nth(1) else {
        eprintln!("usage: gaitcast-test-server <recordings dir>");
        return std::process::ExitCode::FAILURE;
    };
    let gait = SyntheticGait { cadence_hz: 0.9 };
    let config = ServeConfig {
        port: 0,
        recordings_dir: dir.into(),
        batch_ms: 0,
        first_model: false,
        source: SourceSpec::Custom {
            name: "synthetic".into(),
            factory: SyntheticSource::factory(gait),
        },
        ..Default::default()
    };
    let server = match RunningServer::start(config) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("gaitcast-test-server: {e:#}");
            return std::process::ExitCode::FAILURE;
        }
    };
    println!("listening {}", server.addr);
    let mut sink = Vec::new();
    let _eof_or_error = std::io::stdin().read_to_end(&mut sink);
    server.stop();
    std::process::ExitCode::SUCCESS
}
