//! The subcommands.

mod attack;
mod bag;
mod demo;
mod demo_full;
mod eval;
mod grid;
mod launch;
mod learned_eval;
mod record;
mod replay;
mod reproduce;
mod security;
mod sim;
mod topic;
mod train;

use std::sync::OnceLock;

use clap::{Parser, Subcommand};

/// The command line's `--ros-args` sections (with their ending `--`), for the nodes a command
/// starts.
static ROS_ARGS: OnceLock<Vec<String>> = OnceLock::new();

/// Splits argv into the program's arguments and the `--ros-args` sections, as rcl splits
/// them (a section runs to a lone `--` or the end).
pub fn split_ros_args(argv: Vec<String>) -> (Vec<String>, Vec<String>) {
    let mut program = Vec::new();
    let mut ros = Vec::new();
    let mut in_ros = false;
    for (i, arg) in argv.into_iter().enumerate() {
        if i > 0 && arg == "--ros-args" {
            in_ros = true;
            ros.push(arg);
        } else if in_ros {
            in_ros = arg != "--";
            ros.push(arg);
        } else {
            program.push(arg);
        }
    }
    (program, ros)
}

/// Remembers the command line's `--ros-args` sections (once, from `main`).
pub fn set_ros_args(ros: Vec<String>) {
    let _ = ROS_ARGS.set(ros);
}

/// The argv of a node a command starts: `radar` and the command line's `--ros-args`
/// sections (`--ros-args --enclave /radar/observer`, remaps, log levels).
pub fn node_argv() -> Vec<String> {
    let mut v = vec!["radar".to_owned()];
    v.extend(ROS_ARGS.get().cloned().unwrap_or_default());
    v
}

/// RADAR testbed: benchmarks, attacks, training and evaluation of learned controllers for
/// safety-critical plants.
#[derive(Debug, Parser)]
#[command(name = "radar", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: train small PPO and RADAR policies on lane keeping, attack both with a
    /// fresh LSTM adversary through the live ROS 2 graph while recording bags, write a report
    /// (`--builtin`: only the built-in controllers under every simple attack, no training).
    Demo(demo::DemoArgs),
    /// Simulator tools (open-loop rollouts).
    #[command(subcommand)]
    Sim(sim::SimCommand),
    /// IEEE 14-bus power-flow tools.
    #[command(subcommand)]
    Grid(grid::GridCommand),
    /// Train a policy (writes policy.json, policy.safetensors, summary.json).
    Train(train::TrainArgs),
    /// Inspect, echo, verify and recover rosbag2 MCAP bags.
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// Learned attacks: train a fresh adversary against a frozen victim.
    #[command(subcommand)]
    Attack(attack::AttackCommand),
    /// Evaluate a frozen policy under an attack, in process (SPEC §4 metrics).
    Eval(eval::EvalArgs),
    /// Run the five-node ROS 2 graph for N episodes and print the evaluation metrics.
    Launch(launch::LaunchArgs),
    /// Inspect the live ROS 2 graph: list its topics, echo one (no ROS 2 install needed).
    #[command(subcommand)]
    Topic(topic::TopicCommand),
    /// Frozen-policy tools.
    #[command(subcommand)]
    Policy(train::PolicyCommand),
    /// Republish a bag over DDS with its timing and /clock (like `ros2 bag play`), or with
    /// --policy re-run its recorded observations through a frozen policy and compare the
    /// actions with the recorded commands.
    Replay(replay::ReplayArgs),
    /// Record RADAR topics of the live graph into a bag (like `ros2 bag record`).
    Record(record::RecordArgs),
    /// DDS Security (SROS2-compatible): create keystores and enclaves, list enclaves.
    #[command(subcommand)]
    Security(security::SecurityCommand),
    /// Reproduce the paper's evaluation (SPEC §4): plan, run with resume, report.
    Reproduce(reproduce::ReproduceArgs),
}

/// Runs a parsed command line; the exit code on success (0 for every command but
/// `reproduce run-one`, whose code tells a scheduler what happened).
pub fn run(cli: Cli) -> anyhow::Result<std::process::ExitCode> {
    if let Command::Reproduce(a) = &cli.command {
        return reproduce::run(a);
    }
    run_plain(cli).map(|()| std::process::ExitCode::SUCCESS)
}

fn run_plain(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(a) => demo::run(&a),
        Command::Sim(c) => sim::run(c),
        Command::Grid(c) => grid::run(c),
        Command::Train(a) => train::run_train(&a),
        Command::Bag(c) => bag::run(c),
        Command::Topic(c) => topic::run(c),
        Command::Launch(a) => launch::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Attack(c) => attack::run(c),
        Command::Policy(c) => train::run_policy(c),
        Command::Replay(a) => replay::run(&a),
        Command::Record(a) => record::run(&a),
        Command::Security(c) => security::run(c),
        Command::Reproduce(a) => reproduce::run(&a).map(drop),
    }
}

#[cfg(test)]
mod tests {
    use super::split_ros_args;

    fn split(args: &[&str]) -> (Vec<String>, Vec<String>) {
        split_ros_args(args.iter().map(|s| (*s).to_owned()).collect())
    }

    #[test]
    fn ros_sections_are_split_off_as_rcl_splits_them() {
        let (program, ros) = split(&[
            "radar",
            "topic",
            "echo",
            "/radar/state",
            "--ros-args",
            "--enclave",
            "/radar/observer",
            "--",
            "-n",
            "3",
            "--ros-args",
            "--log-level",
            "debug",
        ]);
        assert_eq!(
            program,
            ["radar", "topic", "echo", "/radar/state", "-n", "3"]
        );
        assert_eq!(
            ros,
            [
                "--ros-args",
                "--enclave",
                "/radar/observer",
                "--",
                "--ros-args",
                "--log-level",
                "debug"
            ]
        );
        // A lone `--` outside a section, and argv[0], stay the program's.
        let (program, ros) = split(&["--ros-args", "launch", "--", "x"]);
        assert_eq!(program, ["--ros-args", "launch", "--", "x"]);
        assert!(ros.is_empty());
    }
}
