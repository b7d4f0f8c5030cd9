//! A real `chronyd -x` (never touches the clock) for tests, with a SOCK refclock named PODD and
//! a private command socket; shared by the chrony tests of the SOCK feed and of the daemon.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The running chronyd; killed on drop.
pub(crate) struct Chronyd(Child);

impl Drop for Chronyd {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts chronyd in `d` with `refclock SOCK <d>/chrony.sock refid PODD`; waits until it has
/// created that socket. Returns it, the refclock socket and the command socket.
pub(crate) fn start_chronyd(d: &Path) -> (Chronyd, PathBuf, PathBuf) {
    // chronyd insists the command socket's directory is not accessible to others.
    let cmd_dir = d.join("chronycmd");
    std::fs::create_dir(&cmd_dir).unwrap();
    std::fs::set_permissions(&cmd_dir, std::os::unix::fs::PermissionsExt::from_mode(0o700))
        .unwrap();
    let refsock = d.join("chrony.sock");
    let cmd_sock = cmd_dir.join("chronyd.sock");
    let conf = d.join("chrony.conf");
    let mut f = std::fs::File::create(&conf).unwrap();
    writeln!(f, "refclock SOCK {} refid PODD poll 0 precision 1e-6", refsock.display()).unwrap();
    writeln!(f, "bindcmdaddress {}", cmd_sock.display()).unwrap();
    writeln!(f, "cmdport 0\nport 0").unwrap();
    writeln!(f, "pidfile {}", d.join("chronyd.pid").display()).unwrap();
    writeln!(f, "driftfile {}", d.join("chrony.drift").display()).unwrap();
    drop(f);
    let log = std::fs::File::create(d.join("chronyd.log")).unwrap();
    // -x: never adjust the clock; -d: foreground; -u root: no privilege drop (test dirs).
    let child = Command::new("chronyd")
        .args(["-x", "-d", "-u", "root", "-f"])
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("chronyd (package chrony) is needed");
    let c = Chronyd(child);
    let t0 = Instant::now();
    while !refsock.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "chronyd did not create {}:\n{}",
            refsock.display(),
            chronyd_log(d)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    (c, refsock, cmd_sock)
}

/// What chronyd logged so far (for failure messages).
pub(crate) fn chronyd_log(d: &Path) -> String {
    std::fs::read_to_string(d.join("chronyd.log")).unwrap_or_default()
}

/// `chronyc -h <cmd_sock> args…`, stdout then stderr.
pub(crate) fn chronyc(cmd_sock: &Path, args: &[&str]) -> String {
    let out = Command::new("chronyc")
        .arg("-h")
        .arg(cmd_sock)
        .args(args)
        .output()
        .expect("chronyc (package chrony) is needed");
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}
