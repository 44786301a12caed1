//! `sei_io::pinned`: a pin outlives changes on disk until its session ends.

use sei_io::pinned::{read_bytes, Pins};

/// A pinned file reads as pinned after it changes on disk, by another name too, and as
/// on disk again once its session ends.
#[test]
fn a_pin_outlives_changes_on_disk_until_its_session_ends() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = dir.path().join("a.json");
    std::fs::write(&f, "first").expect("write");
    let mut pins = Pins::new();
    assert_eq!(&*pins.pin(&f, 100).expect("pin"), b"first");
    std::fs::write(&f, "second").expect("write");
    assert_eq!(&*read_bytes(&f, 100).expect("read"), b"first");
    let other = dir.path().join("sub/../a.json");
    assert_eq!(&*read_bytes(&other, 100).expect("read"), b"first");
    assert!(
        read_bytes(&f, 3).is_err(),
        "the limit holds for pinned bytes"
    );
    drop(pins);
    assert_eq!(&*read_bytes(&f, 100).expect("read"), b"second");
    assert!(
        Pins::new().pin(dir.path(), 100).is_err(),
        "a directory is not pinned"
    );
}
