//! `radar`: the RADAR testbed's command-line tool.
//!
//! Exit codes: 0 success, 1 error (the message names the file, field and value), 2 usage.
//!
//! ROS 2 arguments (`--ros-args --enclave NAME -r FROM:=TO --log-level LEVEL …`) may follow
//! any command; they are checked here and go to the nodes the command starts.

mod commands;
mod output;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let (program, ros) = commands::split_ros_args(std::env::args().collect());
    if !ros.is_empty() {
        let mut argv = vec!["radar".to_owned()];
        argv.extend(ros.iter().cloned());
        if let Err(e) = radar_node_runtime::RosArgs::parse(&argv) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    commands::set_ros_args(ros);
    let cli = commands::Cli::parse_from(program);
    match commands::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
