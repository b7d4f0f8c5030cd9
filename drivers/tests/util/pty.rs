//! A pty master whose slave is not held open by the test (so closing the master is an unplug).

#![allow(dead_code)]

use std::fs::File;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

use nix::fcntl::OFlag;
use nix::pty::{grantpt, posix_openpt, ptsname_r, unlockpt};

/// The master side of a fresh pty and its slave's path.
pub(crate) struct PtyMaster {
    pub master: File,
    pub slave: PathBuf,
}

impl PtyMaster {
    pub(crate) fn open() -> Self {
        let m = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).expect("posix_openpt");
        grantpt(&m).expect("grantpt");
        unlockpt(&m).expect("unlockpt");
        let slave = PathBuf::from(ptsname_r(&m).expect("ptsname"));
        let fd: OwnedFd = m.into();
        Self { master: File::from(fd), slave }
    }
}

/// Point `link` at `target` atomically (new symlink renamed over the old one), like podsim does.
pub(crate) fn repoint(link: &Path, target: &Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).expect("symlink");
    std::fs::rename(&tmp, link).expect("rename symlink");
}

/// CPU time (user + system) of the calling thread, ns.
pub(crate) fn thread_cpu_ns() -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid out-pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0);
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}
