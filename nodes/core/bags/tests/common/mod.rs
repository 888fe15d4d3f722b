//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use radar_bags::{BagMessage, BagReader};

/// A fresh directory under the system temp dir, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("radar-bags-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create temp dir");
        Self(path)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Every message of a bag, in order.
pub fn read_all(path: &Path) -> Vec<BagMessage> {
    BagReader::open(path)
        .expect("open bag")
        .messages()
        .collect::<Result<Vec<_>, _>>()
        .expect("read bag")
}

/// (topic, log_time, payload) of messages, for comparisons.
pub fn key(m: &BagMessage) -> (String, u64, u64, Vec<u8>) {
    (
        m.topic.to_string(),
        m.log_time,
        m.publish_time,
        m.data.clone(),
    )
}
