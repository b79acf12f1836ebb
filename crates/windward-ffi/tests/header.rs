//! The committed header is what cbindgen makes of src/lib.rs now; regenerate it with
//! `WINDWARD_BLESS=1 cargo test -p windward-ffi --test header`.
use std::path::Path;

#[test]
fn the_committed_header_is_not_stale() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen reads src/lib.rs")
        .write(&mut generated);
    let path = dir.join("include/windward.h");
    if std::env::var_os("WINDWARD_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writes the header");
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/windward.h is stale: regenerate it with \
         WINDWARD_BLESS=1 cargo test -p windward-ffi --test header"
    );
}
