//! Embeds the Grid2Op daily load profiles listed in `data/grid/profiles/index.csv`, in that
//! order (the last 14 are the evaluation days, SPEC §1.2), so the binary needs no data files.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/grid/profiles");
    let index = dir.join("index.csv");
    println!("cargo:rerun-if-changed={}", index.display());
    let text =
        std::fs::read_to_string(&index).expect("data/grid/profiles/index.csv is part of the crate");
    let mut out = String::from(
        "/// (file name, CSV text) of every embedded profile, in index.csv order.\npub static EMBEDDED: &[(&str, &str)] = &[\n",
    );
    for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
        let file = line
            .split(',')
            .next()
            .expect("index.csv rows start with a file name");
        let path = dir.join(file);
        println!("cargo:rerun-if-changed={}", path.display());
        assert!(path.exists(), "index.csv lists {file}, which is missing");
        writeln!(
            out,
            "    ({file:?}, include_str!({:?})),",
            path.display().to_string()
        )
        .expect("write to String");
    }
    out.push_str("];\n");
    let dest = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("profiles_embedded.rs");
    std::fs::write(dest, out).expect("write OUT_DIR/profiles_embedded.rs");
}
