//! Runs `podsim run` on SocketCAN (`tests/socketcan_run.rs`) for real: natively where the host
//! kernel has AF_CAN, else inside the qemu rig of `drivers/rig` (`run-in-vm.sh`), asserting
//! every test in that binary ran and passed in the guest (names, pass count and boot-to-result
//! time are printed). `PODD_RIG=skip` skips explicitly; a missing rig fails.
//! `PODD_RIG_PODSIM_BIN` names the binary explicitly.
#![allow(clippy::unwrap_used)]

#[path = "../../drivers/rig/guest_tests.rs"]
mod guest_tests;

use std::path::Path;

#[test]
fn podsim_socketcan_tests_pass_in_rig_when_host_lacks_can() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    guest_tests::GuestTests {
        label: "podsim SocketCAN",
        manifest_dir: manifest,
        target: "socketcan_run",
        sources: vec![
            manifest.join("src"),
            manifest.join("tests"),
            manifest.join("scenarios"),
            manifest.join("Cargo.toml"),
            manifest.join("../drivers/src"),
            manifest.join("../drivers/Cargo.toml"),
            manifest.join("../protocols/src"),
        ],
        bin_env: "PODD_RIG_PODSIM_BIN",
        rig_dir: manifest.join("../drivers/rig"),
    }
    .run();
}
