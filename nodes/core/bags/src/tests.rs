//! Unit tests of the crate's internals.

use std::io::Cursor;

use crate::reader::split_index;
use crate::scan::{FramingError, RecordReader, decode_chunk};

#[test]
fn record_reader_reports_truncation_with_offsets() {
    // One complete 2-byte record, then a record claiming 100 bytes with 3 present.
    let mut data = vec![0x0F];
    data.extend_from_slice(&2u64.to_le_bytes());
    data.extend_from_slice(&[1, 2]);
    data.push(0x06);
    data.extend_from_slice(&100u64.to_le_bytes());
    data.extend_from_slice(&[0; 3]);
    let len = data.len() as u64;
    let mut r = RecordReader::new(Cursor::new(data), 0, len, true);
    assert_eq!(r.next_record().expect("first").expect("some"), (0, 0x0F));
    assert_eq!(r.body(), [1, 2]);
    match r.next_record() {
        Err(FramingError::Truncated { offset, reason }) => {
            assert_eq!(offset, 11);
            assert!(
                reason.contains("chunk record declares 100 bytes, only 3 are left"),
                "{reason}"
            );
        }
        other => panic!("expected truncation, got {other:?}"),
    }
    // Fewer than 9 bytes left: also truncation, not a panic.
    let mut r = RecordReader::new(Cursor::new(vec![1, 2, 3]), 0, 3, false);
    assert!(matches!(
        r.next_record(),
        Err(FramingError::Truncated { offset: 0, .. })
    ));
    let mut r = RecordReader::new(Cursor::new(Vec::new()), 0, 0, false);
    assert!(r.next_record().expect("clean end").is_none());
}

#[test]
fn decode_chunk_rejects_bad_headers() {
    assert!(decode_chunk(&[]).is_err());
    // Declares 2 GiB uncompressed: refused before any allocation.
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&(2u64 << 30).to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&0u64.to_le_bytes());
    let err = decode_chunk(&body).expect_err("too large");
    assert!(err.contains("uncompressed bytes"), "{err}");
    // An unknown compression.
    let mut odd = body.clone();
    odd[16..24].copy_from_slice(&10u64.to_le_bytes());
    odd[32..36].copy_from_slice(b"brot");
    assert!(decode_chunk(&odd).expect_err("unknown").contains("brot"));
}

#[test]
fn split_files_sort_numerically() {
    let mut names = vec!["run_10.mcap", "run_2.mcap", "other.mcap", "run_0.mcap"];
    names.sort_by_key(|n| split_index(n));
    assert_eq!(
        names,
        ["other.mcap", "run_0.mcap", "run_2.mcap", "run_10.mcap"]
    );
}

#[test]
fn probe_writes_and_removes() {
    let dir = std::env::temp_dir().join(format!("radar-bags-probe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    crate::writer::probe_for_test(&dir).expect("probe");
    assert_eq!(std::fs::read_dir(&dir).expect("ls").count(), 0);
    std::fs::remove_dir(&dir).expect("rmdir");
}

#[test]
fn library_string_names_both_crates() {
    let lib = crate::library_string();
    assert!(
        lib.starts_with("radar-bags/") && lib.contains("mcap-rust/"),
        "{lib}"
    );
}

#[test]
fn disk_full_errors_are_classified() {
    let e = crate::BagError::io("x", std::io::Error::from(std::io::ErrorKind::StorageFull));
    assert!(matches!(e, crate::BagError::DiskFull { .. }));
    assert!(e.to_string().contains("disk is full"));
}
