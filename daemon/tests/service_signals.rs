//! SIGHUP → reload, SIGTERM → terminate, delivered to this test process by `kill(1)`; and a
//! SIGHUP reload that re-reads the config file and reports the changed device.
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use podd::service::config::{self, DeviceId};
use podd::service::signals::{ServiceSignal, Signals};

#[test]
fn hup_reloads_term_terminates() {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let mut s = Signals::new().unwrap();
        let pid = std::process::id().to_string();
        for (sig, want) in [
            ("-HUP", ServiceSignal::Reload),
            ("-TERM", ServiceSignal::Terminate),
            ("-INT", ServiceSignal::Terminate),
        ] {
            assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
            let got = tokio::time::timeout(Duration::from_secs(5), s.recv())
                .await
                .expect("signal not seen");
            assert_eq!(got, want, "{sig}");
        }
    });
}

#[test]
fn reload_reads_the_file_again() {
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml");
    let text = std::fs::read_to_string(&example).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("podd.toml");
    std::fs::write(&path, &text).unwrap();
    let running = config::load(&path).unwrap();

    std::fs::write(&path, text.replace("path = \"/dev/ttyS1\"", "path = \"/dev/ttyS2\"")).unwrap();
    let (new, d) = config::reload(&path, &running).unwrap();
    assert_eq!(d.devices, vec![DeviceId::Gnss]);
    assert_eq!(new.devices.gnss.unwrap().path, std::path::Path::new("/dev/ttyS2"));

    // A broken file is reported and the running config stays what it was.
    std::fs::write(&path, text.replace("[recording]", "[recordings]")).unwrap();
    let e = config::reload(&path, &running).unwrap_err();
    assert!(e.to_string().contains("recordings"), "{e}");
}
