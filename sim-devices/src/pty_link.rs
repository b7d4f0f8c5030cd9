//! A virtual serial port: a pty whose slave is reachable through a stable symlink that podsim
//! re-points on "replug" (a fresh pty, like a USB adapter coming back as a new tty).
//!
//! The master side is non-blocking: when the reader does not keep up and the pty buffer is full,
//! bytes are dropped and counted (a UART overrun), never queued without bound.

use std::fs::File;
use std::io::Write;
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::openpty;
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};

/// Why a pty link failed.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// A system call failed.
    #[error("{what}: {source}")]
    Sys {
        /// What was being done.
        what: String,
        /// The error.
        source: std::io::Error,
    },
}

fn sys<E: Into<std::io::Error>>(what: impl Into<String>) -> impl FnOnce(E) -> PtyError {
    let what = what.into();
    move |e| PtyError::Sys { what, source: e.into() }
}

/// A pty behind a stable symlink.
#[derive(Debug)]
pub struct PtyLink {
    link: PathBuf,
    master: Option<File>,
    slave: Option<OwnedFd>,
    slave_path: Option<PathBuf>,
    /// Bytes dropped because the pty buffer was full.
    pub overrun_bytes: u64,
    /// Times the link was re-created.
    pub replugs: u64,
}

impl PtyLink {
    /// Create a pty and point `link` at its slave.
    pub fn open(link: &Path) -> Result<Self, PtyError> {
        if let Some(dir) = link.parent() {
            std::fs::create_dir_all(dir).map_err(sys(format!("creating {}", dir.display())))?;
        }
        let mut l = Self {
            link: link.to_path_buf(),
            master: None,
            slave: None,
            slave_path: None,
            overrun_bytes: 0,
            replugs: 0,
        };
        l.plug()?;
        Ok(l)
    }

    /// The stable path.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// The current slave device (`/dev/pts/N`), if plugged.
    pub fn slave_path(&self) -> Option<&Path> {
        self.slave_path.as_deref()
    }

    /// Whether the link is plugged.
    pub fn is_plugged(&self) -> bool {
        self.master.is_some()
    }

    fn plug(&mut self) -> Result<(), PtyError> {
        let pty = openpty(None, None).map_err(sys("openpty"))?;
        let mut t = tcgetattr(pty.slave.as_fd()).map_err(sys("tcgetattr"))?;
        cfmakeraw(&mut t);
        tcsetattr(pty.slave.as_fd(), SetArg::TCSANOW, &t).map_err(sys("tcsetattr"))?;
        let fl = fcntl(pty.master.as_fd(), FcntlArg::F_GETFL).map_err(sys("F_GETFL"))?;
        fcntl(
            pty.master.as_fd(),
            FcntlArg::F_SETFL(OFlag::from_bits_truncate(fl) | OFlag::O_NONBLOCK),
        )
        .map_err(sys("F_SETFL"))?;
        // openpty(3) does not set close-on-exec: a process this one spawns (a daemon under
        // test) would hold the master, and an unplug would never reach that daemon.
        for fd in [pty.master.as_fd(), pty.slave.as_fd()] {
            fcntl(fd, FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC)).map_err(sys("F_SETFD"))?;
        }
        let name = nix::unistd::ttyname(pty.slave.as_fd()).map_err(sys("ttyname"))?;
        // Atomic re-point: a temporary symlink renamed over the stable one.
        let tmp = self.link.with_extension("podsim-tmp");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&name, &tmp)
            .map_err(sys(format!("symlink {}", tmp.display())))?;
        std::fs::rename(&tmp, &self.link)
            .map_err(sys(format!("rename to {}", self.link.display())))?;
        self.master = Some(File::from(pty.master));
        self.slave = Some(pty.slave);
        self.slave_path = Some(name);
        Ok(())
    }

    /// Unplug: remove the symlink and close the pty (a reader sees EOF/EIO).
    pub fn unplug(&mut self) {
        let _ = std::fs::remove_file(&self.link);
        self.master = None;
        self.slave = None;
        self.slave_path = None;
    }

    /// Replug: a new pty behind the same symlink.
    pub fn replug(&mut self) -> Result<(), PtyError> {
        self.unplug();
        self.replugs += 1;
        self.plug()
    }

    /// Reads what the host has written, waiting at most `timeout_ms` for the first byte;
    /// returns 0 when nothing came (or the link is unplugged).
    pub fn read_timeout(&mut self, buf: &mut [u8], timeout_ms: u16) -> usize {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        use std::io::Read;
        let Some(m) = self.master.as_mut() else { return 0 };
        let mut fds = [PollFd::new(m.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(timeout_ms)) {
            Ok(n) if n > 0 => {}
            _ => return 0,
        }
        m.read(buf).unwrap_or_default()
    }

    /// Write bytes now; returns how many were accepted (the rest is counted as overrun).
    pub fn write(&mut self, bytes: &[u8]) -> usize {
        let Some(m) = self.master.as_mut() else { return 0 };
        let mut done = 0;
        while done < bytes.len() {
            match m.write(&bytes[done..]) {
                Ok(0) => break,
                Ok(n) => done += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(_) => break,
            }
        }
        self.overrun_bytes += (bytes.len() - done) as u64;
        done
    }
}

impl Drop for PtyLink {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.link);
    }
}
