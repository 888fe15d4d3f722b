//! Crash safety: a writer that never finishes (forgotten, or its process killed with
//! SIGKILL) loses at most the chunk it was filling, and `recover` salvages the rest, also
//! after the last file is cut at any offset.

mod common;

use std::fs;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command as Process, Stdio};

use common::{TempDir, read_all};
use proptest::prelude::*;
use radar_bags::{
    BagError, BagMetadata, BagReader, BagWriter, FileAction, ProblemKind, WriterOptions, recover,
    verify,
};
use radar_msgs::{Observation, RosMessage};

fn message(i: u64) -> Observation {
    Observation {
        step: i as u32,
        env: "lane_keeping".into(),
        values: vec![i as f64; 4],
        ..Observation::default()
    }
}

fn crash_options() -> WriterOptions {
    WriterOptions {
        chunk_size: 1 << 10,
        ..WriterOptions::default()
    }
}

/// Writes `n` messages and forgets the writer (no finish, no drop: a killed process).
/// Returns, after each closed chunk, (bytes on disk, messages committed).
fn write_and_forget(dir: &Path, n: u64) -> Vec<(u64, u64)> {
    let mut bag = BagWriter::create(dir, crash_options()).expect("create");
    let file = bag.current_file().expect("file").to_owned();
    let mut commits = vec![(fs::metadata(&file).expect("size").len(), 0)];
    for i in 0..n {
        bag.write("/radar/sensor/raw", &message(i), 1_000 + i, 1_000 + i)
            .expect("write");
        let size = fs::metadata(&file).expect("size").len();
        if size != commits.last().map_or(0, |c| c.0) {
            commits.push((size, i + 1));
        }
    }
    std::mem::forget(bag);
    commits
}

fn steps(dir: &Path) -> Vec<u32> {
    read_all(dir)
        .iter()
        .map(|m| m.decode::<Observation>().expect("decodes").step)
        .collect()
}

#[test]
fn an_aged_chunk_is_closed_by_tick_without_a_new_message() {
    let tmp = TempDir::new("aged");
    let dir = tmp.join("bag");
    let options = WriterOptions {
        chunk_max_age: Some(std::time::Duration::from_millis(50)),
        ..WriterOptions::default()
    };
    let mut bag = BagWriter::create(&dir, options).expect("create");
    for i in 0..3 {
        bag.write("/radar/sensor/raw", &message(i), 1_000 + i, 1_000 + i)
            .expect("write");
    }
    // Far below the 1 MiB size limit: only the age closes this chunk.
    assert!(!bag.tick().expect("tick"), "a fresh chunk is not closed");
    std::thread::sleep(std::time::Duration::from_millis(80));
    assert!(bag.tick().expect("tick"), "a 50 ms old chunk is closed");
    assert!(!bag.tick().expect("tick"), "no chunk open");
    bag.write("/radar/sensor/raw", &message(3), 2_000, 2_000)
        .expect("write");
    std::mem::forget(bag);
    let recovered = recover(&dir).expect("recover");
    assert_eq!(recovered.message_count, 3, "{recovered}");
    assert_eq!(steps(&dir), [0, 1, 2]);
}

#[test]
fn without_an_age_limit_tick_keeps_the_chunk_open() {
    let tmp = TempDir::new("no-age");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).expect("create");
    bag.write("/radar/sensor/raw", &message(0), 1_000, 1_000)
        .expect("write");
    std::thread::sleep(std::time::Duration::from_millis(20));
    assert!(!bag.tick().expect("tick"));
    bag.finish().expect("finish");
}

#[test]
fn a_forgotten_writer_loses_only_the_open_chunk() {
    let tmp = TempDir::new("forget");
    let dir = tmp.join("bag");
    let commits = write_and_forget(&dir, 300);
    let committed = commits.last().expect("commits").1;
    assert!(committed > 250 && committed < 300, "{commits:?}");

    // The unfinished file is reported, with a hint.
    let err = BagReader::open(&dir).expect_err("unfinished");
    assert!(matches!(err, BagError::Incomplete { .. }), "{err}");
    assert!(
        err.to_string().contains("radar bag verify --recover"),
        "{err}"
    );
    let report = verify(&dir).expect("verify");
    assert!(!report.is_ok());
    assert!(
        report
            .all_problems()
            .any(|p| p.kind == ProblemKind::Unfinished),
        "{report}"
    );

    let recovered = recover(&dir).expect("recover");
    assert!(
        matches!(recovered.files[0].action, FileAction::Rewritten { .. }),
        "{recovered}"
    );
    assert_eq!(recovered.message_count, committed);
    assert_eq!(steps(&dir), (0..committed as u32).collect::<Vec<_>>());
    assert!(
        dir.join("bag_0.mcap.damaged").is_file(),
        "the original is kept"
    );
    let report = verify(&dir).expect("verify");
    assert!(report.is_ok(), "{report}");
    // A second run changes nothing.
    let again = recover(&dir).expect("recover again");
    assert!(matches!(again.files[0].action, FileAction::Kept));
    assert!(!again.metadata_rewritten);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Copy of a crashed bag, last file cut at a random offset: recover keeps every message
    /// of the chunks that lie wholly before the cut, in order, and nothing else.
    #[test]
    fn truncated_at_any_offset_recovers_complete_chunks(cut in 0.0f64..1.0) {
        let tmp = TempDir::new("cut");
        let dir = tmp.join("bag");
        let commits = write_and_forget(&dir, 120);
        let copy = tmp.join("copy");
        fs::create_dir(&copy).expect("mkdir");
        for entry in fs::read_dir(&dir).expect("ls") {
            let entry = entry.expect("entry");
            fs::copy(entry.path(), copy.join(entry.file_name())).expect("copy");
        }
        let file = copy.join("bag_0.mcap");
        let len = fs::metadata(&file).expect("len").len();
        let at = (len as f64 * cut) as u64;
        fs::OpenOptions::new().write(true).open(&file).expect("open").set_len(at).expect("truncate");
        let report = recover(&copy).expect("recover");
        // All chunks that end (message indexes included) before the cut survive; a chunk cut
        // inside its trailing message index survives too.
        let at_least = commits.iter().filter(|c| c.0 <= at).map(|c| c.1).max().unwrap_or(0);
        let at_most = commits.iter().find(|c| c.0 > at).map_or(u64::MAX, |c| c.1);
        let got = steps(&copy);
        prop_assert!(got.len() as u64 >= at_least && got.len() as u64 <= at_most,
            "cut at {at} of {len}: {} messages, expected {at_least}..={at_most} ({report})", got.len());
        prop_assert_eq!(got, (0..report.message_count as u32).collect::<Vec<_>>());
        let check = verify(&copy).expect("verify");
        prop_assert!(check.is_ok(), "{}", check);
    }
}

#[test]
fn a_finished_bag_cut_in_its_summary_keeps_every_message() {
    let tmp = TempDir::new("cut-summary");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(&dir, crash_options()).expect("create");
    for i in 0..100 {
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
    }
    bag.finish().expect("finish");
    let file = dir.join("bag_0.mcap");
    let len = fs::metadata(&file).expect("len").len();
    fs::OpenOptions::new()
        .write(true)
        .open(&file)
        .expect("open")
        .set_len(len - 50)
        .expect("truncate");
    assert!(matches!(
        BagReader::open(&dir),
        Err(BagError::Incomplete { .. })
    ));
    let report = recover(&dir).expect("recover");
    assert_eq!(report.message_count, 100, "{report}");
    assert_eq!(steps(&dir).len(), 100);
}

#[test]
fn a_split_the_metadata_missed_is_recovered() {
    let tmp = TempDir::new("unlisted");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(&dir, crash_options()).expect("create");
    for i in 0..50 {
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
    }
    bag.split().expect("split");
    let listed = BagMetadata::read(&dir).expect("metadata");
    for i in 50..100 {
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
    }
    bag.split().expect("split");
    for i in 100..130 {
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
    }
    std::mem::forget(bag);
    // As if the recorder died before rewriting metadata.yaml at the second split.
    listed.write_atomic(&dir).expect("old metadata");
    let report = verify(&dir).expect("verify");
    assert!(
        report
            .all_problems()
            .any(|p| p.kind == ProblemKind::UnlistedFile),
        "{report}"
    );
    let recovered = recover(&dir).expect("recover");
    let meta = BagMetadata::read(&dir).expect("metadata");
    assert_eq!(
        meta.relative_file_paths,
        ["bag_0.mcap", "bag_1.mcap", "bag_2.mcap"]
    );
    assert_eq!(meta.message_count, recovered.message_count);
    let got = steps(&dir);
    assert!(got.len() >= 100, "{recovered}");
    assert_eq!(got, (0..got.len() as u32).collect::<Vec<_>>());
    assert!(verify(&dir).expect("verify").is_ok());
}

#[test]
fn metadata_is_written_at_creation_and_readable_mid_recording() {
    let tmp = TempDir::new("meta-mid");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(
        &dir,
        WriterOptions {
            chunk_size: 1 << 10,
            metadata_interval: Some(std::time::Duration::ZERO),
            ..WriterOptions::default()
        },
    )
    .expect("create");
    let meta = BagMetadata::read(&dir).expect("written at creation");
    assert_eq!(meta.relative_file_paths, ["bag_0.mcap"]);
    for i in 0..200 {
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
    }
    let meta = BagMetadata::read(&dir).expect("rewritten after chunks");
    assert!(
        meta.message_count > 150 && meta.message_count <= 200,
        "{}",
        meta.message_count
    );
    assert_eq!(meta.topics[0].message_count, meta.message_count);
    bag.flush().expect("flush");
    assert_eq!(
        BagMetadata::read(&dir).expect("after flush").message_count,
        200
    );
    std::mem::forget(bag);
    assert_eq!(recover(&dir).expect("recover").message_count, 200);
}

const CHILD_ENV: &str = "RADAR_BAGS_CRASH_CHILD_DIR";

/// The process `killed_recorder_loses_at_most_one_chunk` kills: records until killed,
/// printing `committed N` each time a chunk reaches the file.
#[test]
#[ignore = "run by killed_recorder_loses_at_most_one_chunk in a child process"]
fn crash_child_records_until_killed() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut bag = BagWriter::create(&dir, crash_options()).expect("create");
    let file = bag.current_file().expect("file").to_owned();
    let mut size = 0;
    let started = std::time::Instant::now();
    // Bounded, in case the parent died without killing this process.
    for i in 0..2_000_000 {
        if started.elapsed() > std::time::Duration::from_secs(60) {
            break;
        }
        bag.write("/radar/sensor/raw", &message(i), i, i)
            .expect("write");
        let now = fs::metadata(&file).expect("size").len();
        if now != size {
            size = now;
            println!("committed {}", i + 1);
        }
    }
}

#[test]
fn killed_recorder_loses_at_most_one_chunk() {
    let tmp = TempDir::new("sigkill");
    let dir = tmp.join("bag");
    let exe = std::env::current_exe().expect("test binary");
    /// Kills the recorder however the test ends.
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut child = Process::new(exe)
        .args([
            "--exact",
            "crash_child_records_until_killed",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn the recorder");
    let stdout = child.stdout.take().expect("stdout");
    let mut child = Kill(child);
    let mut committed = 0u64;
    for line in BufReader::new(stdout).lines() {
        let line = line.expect("line");
        if let Some(n) = line.strip_prefix("committed ") {
            committed = n.parse().expect("count");
            if committed >= 500 {
                break;
            }
        }
    }
    child.0.kill().expect("SIGKILL"); // Child::kill sends SIGKILL on Unix.
    child.0.wait().expect("reap");
    assert!(committed >= 500, "the recorder stopped early");
    let report = recover(&dir).expect("recover");
    // At least everything it reported on disk; at most what a few more chunks hold.
    assert!(report.message_count >= committed, "{report}");
    let got = steps(&dir);
    assert_eq!(got, (0..got.len() as u32).collect::<Vec<_>>());
    assert!(verify(&dir).expect("verify").is_ok());
    let cdr = message(0).to_cdr();
    assert_eq!(read_all(&dir)[0].data, cdr);
}

#[test]
fn an_empty_file_left_by_a_split_is_made_valid() {
    let tmp = TempDir::new("empty-split");
    let dir = tmp.join("bag");
    let commits = write_and_forget(&dir, 40);
    // Killed right after creating the next file of a split.
    fs::write(dir.join("bag_1.mcap"), b"").expect("write");
    let report = recover(&dir).expect("recover");
    assert_eq!(report.files.len(), 2, "{report}");
    assert!(
        matches!(report.files[1].action, FileAction::Rewritten { .. }),
        "{report}"
    );
    assert_eq!(report.message_count, commits.last().expect("commits").1);
    let check = verify(&dir).expect("verify");
    assert!(check.is_ok(), "{check}");
    assert_eq!(
        BagMetadata::read(&dir)
            .expect("metadata")
            .relative_file_paths,
        ["bag_0.mcap", "bag_1.mcap"]
    );
}
