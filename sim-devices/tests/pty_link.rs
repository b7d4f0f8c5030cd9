//! The pty link: bytes arrive unmodified (raw mode) through the stable symlink; replug re-points it.
#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;

use podsim::pty_link::PtyLink;

fn read_n(path: &std::path::Path, n: usize) -> Vec<u8> {
    let mut f =
        std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NOCTTY).open(path).unwrap();
    let mut buf = vec![0u8; n];
    f.read_exact(&mut buf).unwrap();
    buf
}

#[test]
fn raw_bytes_through_the_symlink_and_replug() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("pos");
    let mut l = PtyLink::open(&link).unwrap();
    let first = std::fs::read_link(&link).unwrap();
    assert!(first.starts_with("/dev/pts"));
    // Open the reader first, then write every byte value including CR, LF, ^C, ^D, XON/XOFF.
    let mut f =
        std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NOCTTY).open(&link).unwrap();
    let data: Vec<u8> = (0..=255u8).collect();
    assert_eq!(l.write(&data), 256);
    let mut got = vec![0u8; 256];
    f.read_exact(&mut got).unwrap();
    assert_eq!(got, data);
    drop(f);

    l.unplug();
    assert!(!link.exists() && !l.is_plugged());
    assert_eq!(l.write(b"lost"), 0);
    l.replug().unwrap();
    assert!(link.exists());
    let reader = std::thread::spawn({
        let link = link.clone();
        move || read_n(&link, 5)
    });
    std::thread::sleep(std::time::Duration::from_millis(100));
    l.write(b"hello");
    assert_eq!(reader.join().unwrap(), b"hello");
    assert_eq!(l.replugs, 1);
    drop(l);
    assert!(std::fs::symlink_metadata(&link).is_err(), "symlink removed on drop");
}
