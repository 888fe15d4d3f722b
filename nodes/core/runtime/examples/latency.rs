//! Loopback latency through the echo node: Observation → echo_node → Command round trips.
//!
//! Starts the `echo_node` example next to this binary (build both first), sends observations
//! at a fixed rate and waits for each command, then prints p50/p90/p99/max of the round trip.
//! Everything stays on loopback (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, own domain).
//!
//! ```sh
//! cargo build --release -p radar-node-runtime --examples
//! target/release/examples/latency --n 2000 --rate 500 --domain 48
//! ```

use std::process::{Command as Process, ExitCode, Stdio};
use std::time::{Duration, Instant};

use radar_msgs::{Observation, topics};
use radar_node_runtime::{NodeOptions, RuntimeError};

struct Options {
    n: usize,
    rate_hz: f64,
    domain: u16,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        n: 1000,
        rate_hz: 200.0,
        domain: 48,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let value = args
            .get(i + 1)
            .ok_or_else(|| format!("{} expects a value", args[i]))?;
        match args[i].as_str() {
            "--n" => o.n = value.parse().map_err(|e| format!("--n: {e}"))?,
            "--rate" => o.rate_hz = value.parse().map_err(|e| format!("--rate: {e}"))?,
            "--domain" => o.domain = value.parse().map_err(|e| format!("--domain: {e}"))?,
            other => return Err(format!("unknown argument {other} (--n, --rate, --domain)")),
        }
        i += 2;
    }
    if o.n == 0 || o.rate_hz <= 0.0 || !o.rate_hz.is_finite() {
        return Err("--n and --rate must be positive".into());
    }
    Ok(o)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let rank = (p / 100.0 * (sorted.len() - 1) as f64).round() as usize;
    sorted[rank.min(sorted.len() - 1)]
}

fn measure(o: &Options, echo: &mut std::process::Child) -> Result<Vec<f64>, RuntimeError> {
    let mut probe = NodeOptions::new("latency_probe")
        .namespace("/radar")
        .args(["latency"])
        .env([
            ("ROS_DOMAIN_ID", o.domain.to_string()),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST".to_owned()),
        ])
        .build()?;
    let observations = probe.publisher(topics::SENSOR_ATTACKED)?;
    let commands = probe.subscription(topics::CMD_RAW)?;
    let observation = |step: u32| Observation {
        step,
        env: "lane_keeping".into(),
        names: (0..8).map(|i| format!("x{i}[1]")).collect(),
        values: (0..8).map(f64::from).collect(),
        ..Observation::default()
    };
    // Warm up: until the echo node answers (discovery and matching done).
    let start = Instant::now();
    loop {
        if let Ok(Some(status)) = echo.try_wait() {
            return Err(RuntimeError::other(format!(
                "echo_node exited early: {status}"
            )));
        }
        if start.elapsed() > Duration::from_secs(20) {
            return Err(RuntimeError::other("echo_node never answered within 20 s"));
        }
        observations.publish(&observation(u32::MAX))?;
        if commands.recv_timeout(Duration::from_millis(100)).is_some() {
            break;
        }
    }
    while commands.take().is_some() {}
    let period = Duration::from_secs_f64(1.0 / o.rate_hz);
    let mut rtts = Vec::with_capacity(o.n);
    let mut lost = 0usize;
    let mut slow_publishes = 0usize;
    let mut next = Instant::now();
    for i in 0..o.n {
        let step = u32::try_from(i).unwrap_or(u32::MAX - 1);
        let sent = Instant::now();
        observations.publish(&observation(step))?;
        let publish_us = sent.elapsed().as_secs_f64() * 1e6;
        if publish_us > 5_000.0 {
            slow_publishes += 1;
            log::warn!("publish of step {step} took {publish_us:.0} us");
        }
        let deadline = sent + Duration::from_secs(1);
        loop {
            let now = Instant::now();
            if now >= deadline {
                lost += 1;
                break;
            }
            match commands.recv_timeout(deadline - now) {
                Some(c) if c.step == step => {
                    rtts.push(sent.elapsed().as_secs_f64() * 1e6);
                    break;
                }
                Some(_) => {}
                None => {}
            }
        }
        next += period;
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    if slow_publishes > 0 {
        log::warn!("{slow_publishes} publishes took more than 5 ms");
    }
    if lost > 0 {
        log::warn!("{lost} of {} observations got no command within 1 s", o.n);
    }
    Ok(rtts)
}

fn main() -> ExitCode {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("latency: {e}");
            return ExitCode::from(2);
        }
    };
    let echo_path = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join("echo_node")))
        .filter(|p| p.exists());
    let Some(echo_path) = echo_path else {
        eprintln!("latency: echo_node not found next to this binary; build the examples first");
        return ExitCode::from(2);
    };
    let mut echo = match Process::new(&echo_path)
        .env("ROS_DOMAIN_ID", o.domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .args(["--ros-args", "--log-level", "warn"])
        .stdout(Stdio::null())
        .spawn()
    {
        Ok(child) => child,
        Err(e) => {
            eprintln!("latency: cannot start {}: {e}", echo_path.display());
            return ExitCode::from(1);
        }
    };
    let result = measure(&o, &mut echo);
    // SIGTERM: the echo node should shut down cleanly with exit code 0.
    let _ = Process::new("kill")
        .args(["-TERM", &echo.id().to_string()])
        .status();
    let status = echo.wait();
    let rtts = match result {
        Ok(r) if !r.is_empty() => r,
        Ok(_) => {
            eprintln!("latency: no round trip completed");
            return ExitCode::from(1);
        }
        Err(e) => {
            eprintln!("latency: {e}");
            let _ = echo.kill();
            return ExitCode::from(e.exit_code());
        }
    };
    let mut sorted = rtts.clone();
    sorted.sort_by(f64::total_cmp);
    let mean = sorted.iter().sum::<f64>() / sorted.len() as f64;
    println!(
        "round trips: {} at {} Hz (Observation -> echo_node -> Command, loopback, domain {})",
        sorted.len(),
        o.rate_hz,
        o.domain
    );
    println!(
        "round trip us: p50 {:.0}  p90 {:.0}  p99 {:.0}  max {:.0}  mean {:.0}",
        percentile(&sorted, 50.0),
        percentile(&sorted, 90.0),
        percentile(&sorted, 99.0),
        sorted[sorted.len() - 1],
        mean
    );
    match status {
        Ok(s) => println!("echo_node exit after SIGTERM: {s}"),
        Err(e) => println!("echo_node: {e}"),
    }
    ExitCode::SUCCESS
}
