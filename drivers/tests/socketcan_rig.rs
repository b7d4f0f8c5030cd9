//! Runs the SocketCAN tests (`tests/socketcan.rs`) for real: natively where the host kernel has
//! AF_CAN, else inside the qemu rig (`rig/run-in-vm.sh`), asserting every test passed there.
//! The logic is shared with podsim's rig test: `rig/guest_tests.rs`.

#![allow(clippy::unwrap_used)]

#[path = "../rig/guest_tests.rs"]
mod guest_tests;

use std::path::Path;

#[test]
fn socketcan_tests_pass_in_rig_when_host_lacks_can() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    guest_tests::GuestTests {
        label: "SocketCAN",
        manifest_dir: manifest,
        target: "socketcan",
        sources: vec![
            manifest.join("src"),
            manifest.join("tests"),
            manifest.join("Cargo.toml"),
            manifest.join("../protocols/src"),
        ],
        bin_env: "PODD_RIG_SOCKETCAN_BIN",
        rig_dir: manifest.join("rig"),
    }
    .run();
}
