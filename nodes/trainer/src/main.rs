//! `radar-trainer`: the trainer node (see README.md).

use radar_node_runtime::{NodeOptions, run};

fn main() -> std::process::ExitCode {
    run(
        NodeOptions::new("trainer").namespace("/radar"),
        radar_trainer_node::run_node,
    )
}
