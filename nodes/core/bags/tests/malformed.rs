//! Malformed and foreign input: always a clear error (or a verify problem), never a panic.

mod common;

use std::collections::BTreeMap;
use std::fs;
use std::io::BufWriter;
use std::path::Path;

use common::{TempDir, read_all};
use proptest::prelude::*;
use radar_bags::{
    BagError, BagReader, BagWriter, Compression, FileAction, ProblemKind, WriterOptions, recover,
    sample, verify,
};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Opens, lists, reads, verifies and recovers `dir`, whatever it holds; returns whether the
/// bag read cleanly.
fn exercise(dir: &Path) -> bool {
    let clean = match BagReader::open(dir) {
        Ok(bag) => {
            let _ = bag.info();
            bag.messages().all(|m| m.is_ok())
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            false
        }
    };
    let report = verify(dir).expect("verify reads any directory");
    let _ = report.to_string();
    let _ = recover(dir);
    clean
}

fn one_file_bag(tmp: &TempDir, bytes: &[u8]) -> std::path::PathBuf {
    let dir = tmp.join("bag");
    fs::create_dir_all(&dir).expect("mkdir");
    fs::write(dir.join("bag_0.mcap"), bytes).expect("write");
    dir
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_are_an_error(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let tmp = TempDir::new("fuzz");
        let dir = one_file_bag(&tmp, &bytes);
        prop_assert!(BagReader::open(dir.join("bag_0.mcap")).is_err());
        prop_assert!(!exercise(&dir));
    }

    #[test]
    fn arbitrary_records_after_the_magic_are_an_error(
        records in proptest::collection::vec((any::<u8>(), proptest::collection::vec(any::<u8>(), 0..64), any::<bool>()), 0..12),
    ) {
        // Plausible framing (opcode, length, body) with random opcodes, lengths and bodies,
        // some lengths lying.
        let mut bytes = MAGIC.to_vec();
        for (op, body, lie) in &records {
            bytes.push(*op % 0x12);
            let len = if *lie { u64::MAX - body.len() as u64 } else { body.len() as u64 };
            bytes.extend_from_slice(&len.to_le_bytes());
            bytes.extend_from_slice(body);
        }
        bytes.extend_from_slice(MAGIC);
        let tmp = TempDir::new("fuzz-records");
        let dir = one_file_bag(&tmp, &bytes);
        prop_assert!(BagReader::open(&dir).is_err());
        exercise(&dir);
    }
}

/// A valid bag's bytes, for mutation.
fn valid_bag_bytes() -> Vec<u8> {
    let tmp = TempDir::new("valid");
    let dir = tmp.join("v");
    let options = WriterOptions {
        chunk_size: 700,
        file_stem: Some("v".into()),
        ..WriterOptions::default()
    };
    sample::write_sample_bag(&dir, options, 2).expect("write");
    fs::read(dir.join("v_0.mcap")).expect("read")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 150, ..ProptestConfig::default() })]

    #[test]
    fn mutated_valid_files_never_panic(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let mut bytes = valid_bag_bytes();
        for (at, value) in &flips {
            let i = at.index(bytes.len());
            bytes[i] ^= value | 1;
        }
        if let Some(cut) = cut {
            bytes.truncate(cut.index(bytes.len()));
        }
        let tmp = TempDir::new("mutated");
        let dir = one_file_bag(&tmp, &bytes);
        exercise(&dir);
    }

    /// The summary is trusted for counts, times and the chunk index: damage there too must
    /// not panic (e.g. statistics whose end time precedes their start).
    #[test]
    fn mutated_summaries_never_panic(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
    ) {
        let mut bytes = valid_bag_bytes();
        let tail = bytes.len() / 3;
        let start = bytes.len() - tail;
        for (at, value) in &flips {
            let i = start + at.index(tail);
            bytes[i] ^= value | 1;
        }
        let tmp = TempDir::new("mutated-summary");
        let dir = one_file_bag(&tmp, &bytes);
        exercise(&dir);
    }
}

#[test]
fn not_mcap_files_are_named() {
    let tmp = TempDir::new("notmcap");
    let empty = tmp.join("empty.mcap");
    fs::write(&empty, b"").expect("write");
    let text = tmp.join("text.mcap");
    fs::write(&text, b"rosbag2_bagfile_information: {}\n").expect("write");
    let short = tmp.join("short.mcap");
    fs::write(&short, &MAGIC[..5]).expect("write");
    for (path, needle) in [(&empty, "empty"), (&text, "not the MCAP magic")] {
        match BagReader::open(path) {
            Err(e @ BagError::NotMcap { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(needle)
                        && msg.contains(path.file_name().and_then(|n| n.to_str()).unwrap_or("")),
                    "{msg}"
                );
            }
            other => panic!("{}: expected NotMcap, got {other:?}", path.display()),
        }
    }
    assert!(matches!(
        BagReader::open(&short),
        Err(BagError::Incomplete { .. })
    ));
    let report = verify(&text).expect("verify");
    assert_eq!(report.files[0].problems[0].kind, ProblemKind::NotMcap);
}

/// An MCAP file written with the mcap crate directly (profile, schema encoding and message
/// encoding chosen by the test).
fn foreign_mcap(path: &Path, profile: &str, schema_encoding: &str, message_encoding: &str) {
    let file = BufWriter::new(fs::File::create(path).expect("create"));
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .create(file)
        .expect("writer");
    let schema = w
        .add_schema(
            "std_msgs/msg/Header",
            schema_encoding,
            b"builtin_interfaces/Time stamp\nstring frame_id",
        )
        .expect("schema");
    let channel = w
        .add_channel(schema, "/x", message_encoding, &BTreeMap::new())
        .expect("channel");
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 1,
            log_time: 5,
            publish_time: 5,
        },
        &[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0],
    )
    .expect("message");
    w.finish().expect("finish");
}

#[test]
fn foreign_profiles_and_encodings_are_errors() {
    let tmp = TempDir::new("foreign");
    let ok = tmp.join("ok.mcap");
    foreign_mcap(&ok, "ros2", "ros2msg", "cdr");
    let bag = BagReader::open(&ok).expect("a plain mcap-crate ros2 file reads");
    assert_eq!(bag.messages().count(), 1);
    assert_eq!(bag.echo("/x").expect("echo").count(), 1);

    let profile = tmp.join("profile.mcap");
    foreign_mcap(&profile, "", "ros2msg", "cdr");
    match BagReader::open(&profile) {
        Err(BagError::WrongProfile { profile, .. }) => assert_eq!(profile, ""),
        other => panic!("expected WrongProfile, got {other:?}"),
    }
    let schema = tmp.join("schema.mcap");
    foreign_mcap(&schema, "ros2", "protobuf", "cdr");
    match BagReader::open(&schema) {
        Err(e @ BagError::UnknownSchemaEncoding { .. }) => {
            assert!(e.to_string().contains("\"protobuf\""), "{e}")
        }
        other => panic!("expected UnknownSchemaEncoding, got {other:?}"),
    }
    let encoding = tmp.join("encoding.mcap");
    foreign_mcap(&encoding, "ros2", "ros2msg", "json");
    assert!(matches!(
        BagReader::open(&encoding),
        Err(BagError::UnsupportedMessageEncoding { .. })
    ));
    let kinds: Vec<ProblemKind> = [&profile, &schema, &encoding]
        .iter()
        .map(|p| verify(p).expect("verify").files[0].problems[0].kind)
        .collect();
    assert_eq!(
        kinds,
        [
            ProblemKind::WrongProfile,
            ProblemKind::Encoding,
            ProblemKind::Encoding
        ]
    );
}

#[test]
fn bag_directory_errors() {
    let tmp = TempDir::new("dirs");
    assert!(matches!(
        BagReader::open(tmp.join("nothing")),
        Err(BagError::NotFound { .. })
    ));
    let empty = tmp.join("empty");
    fs::create_dir(&empty).expect("mkdir");
    assert!(matches!(
        BagReader::open(&empty),
        Err(BagError::EmptyBag { .. })
    ));

    let dir = tmp.join("bag");
    sample::write_sample_bag(&dir, WriterOptions::default(), 1).expect("write");
    let meta_path = dir.join("metadata.yaml");
    let good = fs::read_to_string(&meta_path).expect("read");

    fs::write(&meta_path, good.replace("bag_0.mcap", "bag_7.mcap")).expect("write");
    match BagReader::open(&dir) {
        Err(e @ BagError::MissingFile { .. }) => {
            assert!(e.to_string().contains("bag_7.mcap"), "{e}")
        }
        other => panic!("expected MissingFile, got {other:?}"),
    }
    let report = verify(&dir).expect("verify");
    let kinds: Vec<ProblemKind> = report.all_problems().map(|p| p.kind).collect();
    assert!(
        kinds.contains(&ProblemKind::MissingFile) && kinds.contains(&ProblemKind::UnlistedFile),
        "{report}"
    );

    fs::write(
        &meta_path,
        good.replace(
            "storage_identifier: \"mcap\"",
            "storage_identifier: sqlite3",
        ),
    )
    .expect("write");
    assert!(matches!(
        BagReader::open(&dir),
        Err(BagError::Unsupported {
            what: "storage",
            ..
        })
    ));
    fs::write(
        &meta_path,
        good.replace("compression_mode: \"\"", "compression_mode: FILE"),
    )
    .expect("write");
    assert!(matches!(
        BagReader::open(&dir),
        Err(BagError::Unsupported { .. })
    ));
    fs::write(&meta_path, "rosbag2_bagfile_information:\n  version: [\n").expect("write");
    assert!(matches!(
        BagReader::open(&dir),
        Err(BagError::Metadata { .. })
    ));

    // Counts that disagree with the files are a verify problem; recover rewrites them.
    // One step: one message per topic.
    let n = sample::sample_topics().len();
    fs::write(
        &meta_path,
        good.replace(
            &format!("  message_count: {n}\n"),
            &format!("  message_count: {}\n", n + 1),
        ),
    )
    .expect("write");
    let report = verify(&dir).expect("verify");
    assert!(
        report
            .all_problems()
            .any(|p| p.kind == ProblemKind::CountMismatch),
        "{report}"
    );
    let recovered = recover(&dir).expect("recover");
    assert!(recovered.metadata_rewritten);
    assert!(matches!(recovered.files[0].action, FileAction::Kept));
    assert_eq!(fs::read_to_string(&meta_path).expect("read"), good);
    fs::remove_file(&meta_path).expect("rm");
    assert_eq!(
        read_all(&dir).len(),
        n,
        "without metadata.yaml the *.mcap files are read"
    );
    assert!(!verify(&dir).expect("verify").is_ok());
    recover(&dir).expect("recover");
    assert_eq!(fs::read_to_string(&meta_path).expect("read"), good);
}

/// A 6-step sample bag in `tmp/bag` of uncompressed 1 KiB chunks with one byte changed in the
/// first record holding `needle` (its chunk's CRC no longer matches): (the bag, the messages
/// written, the file's bytes after the change).
fn sample_bag_damaged_at(
    tmp: &TempDir,
    needle: &[u8],
) -> (std::path::PathBuf, Vec<sample::SampleMessage>, Vec<u8>) {
    let dir = tmp.join("bag");
    let options = WriterOptions {
        chunk_size: 1 << 10,
        compression: Compression::None,
        ..WriterOptions::default()
    };
    let (_, written) = sample::write_sample_bag(&dir, options, 6).expect("write");
    let file = dir.join("bag_0.mcap");
    let mut bytes = fs::read(&file).expect("read");
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("found");
    bytes[at] = b'E';
    fs::write(&file, &bytes).expect("write");
    (dir, written, bytes)
}

#[test]
fn a_corrupt_chunk_is_an_error_and_recover_skips_it() {
    let tmp = TempDir::new("badchunk");
    // A string inside the third chunk's records: its CRC no longer matches.
    let (dir, written, _) = sample_bag_damaged_at(&tmp, b"env-4-");
    let bag = BagReader::open(&dir).expect("the summary is intact");
    let err = bag.messages().find_map(Result::err).expect("a read error");
    assert!(
        matches!(err, BagError::Corrupt { .. }) && err.to_string().contains("CRC"),
        "{err}"
    );
    let report = verify(&dir).expect("verify");
    assert!(
        report
            .all_problems()
            .any(|p| p.kind == ProblemKind::BadChunk),
        "{report}"
    );
    let recovered = recover(&dir).expect("recover");
    let got = read_all(&dir);
    assert!(got.len() < written.len() && !got.is_empty(), "{recovered}");
    // What survives is byte-identical to what was written.
    for m in &got {
        assert!(
            written
                .iter()
                .any(|w| w.cdr == m.data && w.log_time == m.log_time)
        );
    }
    assert!(verify(&dir).expect("verify").is_ok());
}

#[test]
fn writer_refuses_bad_directories() {
    let tmp = TempDir::new("writer-dirs");
    let full = tmp.join("full");
    fs::create_dir(&full).expect("mkdir");
    fs::write(full.join("x"), b"x").expect("write");
    assert!(matches!(
        BagWriter::create(&full, WriterOptions::default()),
        Err(BagError::DirectoryNotEmpty { entries: 1, .. })
    ));
    let file = tmp.join("file");
    fs::write(&file, b"x").expect("write");
    assert!(matches!(
        BagWriter::create(&file, WriterOptions::default()),
        Err(BagError::NotADirectory { .. })
    ));
    // Below a regular file, and in /proc: not writable (even as root).
    assert!(matches!(
        BagWriter::create(file.join("bag"), WriterOptions::default()),
        Err(BagError::Unwritable { .. })
    ));
    if Path::new("/proc/self").exists() {
        assert!(matches!(
            BagWriter::create("/proc/radar-bags-test", WriterOptions::default()),
            Err(BagError::Unwritable { .. })
        ));
    }
    // An existing empty directory is fine; the probe leaves nothing behind.
    let empty = tmp.join("empty");
    fs::create_dir(&empty).expect("mkdir");
    BagWriter::create(&empty, WriterOptions::default())
        .expect("empty dir")
        .finish()
        .expect("finish");
    let mut names: Vec<String> = fs::read_dir(&empty)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["empty_0.mcap", "metadata.yaml"]);
}

const DISK_FULL_ENV: &str = "RADAR_BAGS_DISK_FULL_DIR";

/// Runs inside a mount namespace with a 256 KiB tmpfs at the directory given.
#[test]
#[ignore = "run by a_full_disk_is_reported in a child process"]
fn disk_full_child() {
    let Ok(dir) = std::env::var(DISK_FULL_ENV) else {
        return;
    };
    let dir = Path::new(&dir);
    // The probe (one chunk of 1 MiB) does not fit: refused before recording.
    let err = BagWriter::create(dir.join("a"), WriterOptions::default()).expect_err("probe");
    println!(
        "probe: {}",
        if matches!(err, BagError::DiskFull { .. }) {
            "DiskFull"
        } else {
            "other"
        }
    );
    println!(
        "left: {}",
        fs::read_dir(dir).map(|d| d.count()).unwrap_or(99)
    );
    // Small chunks pass the probe; then the disk fills while recording.
    let options = WriterOptions {
        chunk_size: 16 << 10,
        compression: Compression::None,
        ..WriterOptions::default()
    };
    let mut bag = BagWriter::create(dir.join("b"), options).expect("small probe fits");
    let payload = vec![7u8; 4000];
    let mut cdr = vec![0, 1, 0, 0];
    cdr.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    cdr.extend_from_slice(&payload);
    let mut result = Ok(());
    for i in 0..1000 {
        result = bag.write_raw("/x", "std_msgs/msg/Float64MultiArray", &cdr, i, i);
        if result.is_err() {
            break;
        }
    }
    println!(
        "record: {}",
        match &result {
            Err(BagError::DiskFull { .. }) => "DiskFull",
            Err(_) => "other",
            Ok(()) => "ok",
        }
    );
    let again = bag.write_raw("/x", "std_msgs/msg/Float64MultiArray", &cdr, 0, 0);
    println!(
        "after: {}",
        if matches!(again, Err(BagError::WriterFailed { .. })) {
            "WriterFailed"
        } else {
            "other"
        }
    );
    std::mem::forget(bag);
}

#[test]
fn a_full_disk_is_reported() {
    let tmp = TempDir::new("diskfull");
    let mount = tmp.join("mnt");
    fs::create_dir(&mount).expect("mkdir");
    let exe = std::env::current_exe().expect("test binary");
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs '{}' && exec '{}' --exact disk_full_child --ignored --nocapture --test-threads=1",
        mount.display(),
        exe.display()
    );
    let Ok(out) = std::process::Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .env(DISK_FULL_ENV, &mount)
        .output()
    else {
        eprintln!("skipped: no unshare");
        return;
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !stdout.contains("probe:") {
        eprintln!(
            "skipped: cannot mount a tmpfs here ({})",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        return;
    }
    assert!(stdout.contains("probe: DiskFull"), "{stdout}");
    assert!(
        stdout.contains("left: 0"),
        "the refused bag directory is removed: {stdout}"
    );
    assert!(stdout.contains("record: DiskFull"), "{stdout}");
    assert!(stdout.contains("after: WriterFailed"), "{stdout}");
}

/// A bag in `tmp/bag` whose metadata.yaml lists `listed` instead of its own file, and a
/// victim file `tmp/victim/x.mcap` (a valid MCAP file) outside it; returns (bag, victim).
fn bag_listing(tmp: &TempDir, listed: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = tmp.join("bag");
    let options = WriterOptions {
        file_stem: Some("bag".into()),
        ..WriterOptions::default()
    };
    sample::write_sample_bag(&dir, options, 2).expect("write");
    let victim = tmp.join("victim/x.mcap");
    fs::create_dir_all(victim.parent().expect("parent")).expect("mkdir");
    // Truncated, so that recovery would want to rewrite it.
    let bytes = valid_bag_bytes();
    fs::write(&victim, &bytes[..bytes.len() / 2]).expect("victim");
    let meta = dir.join("metadata.yaml");
    let text = fs::read_to_string(&meta).expect("metadata");
    let listed = listed.replace("VICTIM", victim.to_str().expect("utf-8"));
    let text = text.replace("- \"bag_0.mcap\"", &format!("- \"{listed}\""));
    fs::write(&meta, text).expect("rewrite");
    assert!(
        fs::read_to_string(&meta)
            .expect("metadata")
            .contains(&listed)
    );
    (dir, victim)
}

#[test]
fn a_bag_never_reads_or_rewrites_a_file_outside_its_directory() {
    for (case, listed) in [
        ("dotdot", "../victim/x.mcap"),
        ("absolute", "VICTIM"),
        ("symlink", "link.mcap"),
    ] {
        let tmp = TempDir::new(&format!("outside-{case}"));
        let (dir, victim) = bag_listing(&tmp, listed);
        if case == "symlink" {
            std::os::unix::fs::symlink(&victim, dir.join("link.mcap")).expect("symlink");
        }
        let before = fs::read(&victim).expect("victim");
        let err = BagReader::open(&dir).expect_err(case);
        let msg = err.to_string();
        assert!(
            msg.contains("leaves the bag directory")
                || msg.contains("absolute path")
                || msg.contains("not inside the bag directory"),
            "{case}: {msg}"
        );
        let report = verify(&dir).expect("verify");
        assert!(!report.is_ok(), "{case}: {report}");
        let _ = recover(&dir);
        assert_eq!(
            fs::read(&victim).expect("victim"),
            before,
            "{case}: victim changed"
        );
        let damaged = tmp.join("victim/x.mcap.damaged");
        assert!(
            !damaged.exists(),
            "{case}: recovery renamed a file outside the bag"
        );
    }
}

/// Garbage in the first chunk, where the writer put every channel definition: the intact
/// summary section still defines the channels, so every later chunk is salvaged, and the
/// report says exactly what was lost.
#[test]
fn a_damaged_first_chunk_loses_only_its_own_messages() {
    let tmp = TempDir::new("firstchunk");
    let (dir, written, bytes) = sample_bag_damaged_at(&tmp, b"env-0-");
    // The summary (intact) says how many chunks there are.
    let chunks = BagReader::open(&dir)
        .expect("open")
        .info()
        .expect("info")
        .files[0]
        .chunk_count;
    assert!(chunks >= 3, "{chunks} chunks");
    let recovered = recover(&dir).expect("recover");
    let got = read_all(&dir);
    let FileAction::Rewritten {
        bytes_dropped,
        messages_lost,
        ..
    } = &recovered.files[0].action
    else {
        panic!("not rewritten: {recovered}")
    };
    let lost = messages_lost.expect("the summary says how many there were");
    assert!(
        lost > 0 && (lost as usize) < written.len() / 2,
        "{recovered}"
    );
    assert_eq!(got.len() + lost as usize, written.len(), "{recovered}");
    // Only the damaged chunk's bytes are lost (not the summary, not the later chunks).
    assert!(
        *bytes_dropped > 0 && *bytes_dropped < (bytes.len() / 2) as u64,
        "{recovered}"
    );
    // The last message written is there, byte for byte.
    let last = written.last().expect("messages");
    assert!(
        got.iter()
            .any(|m| m.data == last.cdr && m.log_time == last.log_time)
    );
    assert!(verify(&dir).expect("verify").is_ok());
    assert!(
        recovered
            .to_string()
            .contains(&format!("{lost} messages and")),
        "{recovered}"
    );
}
