//! podd's VISCA codec against two independent clients from PyPI, `visca-over-ip` 0.5.2 (VISCA
//! over IP, UDP) and `pyvisca` 0.1.9 (serial), run by `visca_pylibs.py` beside this file
//! against a fake camera whose replies podd encodes:
//!
//! * every byte the clients send, for every command and inquiry that both they and podd type,
//!   decodes with podd's decoder to exactly the message podd would encode for that call, and
//!   re-encodes to the same bytes (VISCA-over-IP header included);
//! * the clients read podd's replies (zoom position, focus mode, power, the six errors) as
//!   podd means them;
//! * visca-over-ip's sequence numbers: RESET, then one number per datagram, +1 each.
//!
//! Neither client is optional: without a Python that imports both, the test fails and says
//! how to install them (`requirements-test.txt`, installed by `.ci/run`).
//!
//! Found along the way (asserted, so a change shows): pyvisca's `cancel()` sends `IF_Clear`
//! (`81 01 00 01 FF`), not `CommandCancel` (`8x 2p FF`); visca-over-ip's `set_power` sends
//! its command four times; its first datagram after RESET carries sequence number 2; it sends
//! inquiries as payload type 0100 (command) where Sony's manual says 0110 (podd sends 0110 and
//! accepts either).

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command as Process;

use protocols::visca::ip::{self, Control, Datagram, Payload, PayloadType};
use protocols::visca::*;
use serde_json::{Value, json};

const A1: Address = Address::ONE;

fn python() -> PathBuf {
    let mut cands: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("PODD_VISCA_PYTHON") {
        cands.push(p.into());
    }
    cands.push("python3".into());
    for c in &cands {
        let ok = Process::new(c)
            .args(["-c", "import visca_over_ip, pyvisca.visca"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return c.clone();
        }
    }
    panic!(
        "no Python with visca-over-ip and pyvisca among {cands:?}: install them with \
         `python3 -m pip install visca-over-ip==0.5.2 pyvisca==0.1.9` (requirements-test.txt; \
         .ci/run does this), or point PODD_VISCA_PYTHON at such an interpreter"
    );
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect::<Vec<_>>().join(" ")
}

fn unhex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|h| u8::from_str_radix(h, 16).unwrap()).collect()
}

fn sp(s: i64) -> Speed {
    Speed::new(s.unsigned_abs() as u8).unwrap()
}

fn sock(s: u8) -> Socket {
    Socket::new(s).unwrap()
}

fn reply(body: ReplyBody) -> Reply {
    Reply { from: A1, body }
}

/// One call of a client: the method, its arguments, the replies the camera gives to each
/// request, what podd says the client must send, and what the call must return.
struct Case {
    lib: &'static str,
    method: &'static str,
    args: Value,
    replies: Vec<Reply>,
    sends: Vec<Request>,
    result: Value,
}

fn ack_done() -> Vec<Reply> {
    vec![reply(ReplyBody::Ack(sock(1))), reply(ReplyBody::Completion(sock(1)))]
}

fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    let c = |m: Command| Request::command(A1, m);
    let q = |m: Inquiry| Request::inquiry(A1, m);
    let mut ip = |method, args: Value, replies, sends, result| {
        v.push(Case { lib: "visca_over_ip", method, args, replies, sends, result })
    };
    ip("__init__", json!([]), ack_done(), vec![c(Command::IfClear)], Value::Null);
    for s in -7i64..=7 {
        let m = match s {
            0 => Command::ZoomStop,
            s if s > 0 => Command::ZoomTeleAt(sp(s)),
            s => Command::ZoomWideAt(sp(s)),
        };
        ip("zoom", json!([s]), ack_done(), vec![c(m)], Value::Null);
        let m = match s {
            0 => Command::FocusStop,
            s if s > 0 => Command::FocusNearAt(sp(s)),
            s => Command::FocusFarAt(sp(s)),
        };
        ip("manual_focus", json!([s]), ack_done(), vec![c(m)], Value::Null);
    }
    for z in [0u16, 0x1234, 0x2000, 0x3FFF, 0x4000] {
        let frac = f64::from(z) / 16384.0;
        ip("zoom_to", json!([frac]), ack_done(), vec![c(Command::ZoomDirect(z))], Value::Null);
    }
    for (mode, m) in [
        ("auto", Command::FocusAuto),
        ("manual", Command::FocusManual),
        ("auto/manual", Command::FocusAutoManualToggle),
        ("one push trigger", Command::FocusOnePush),
        ("infinity", Command::FocusInfinity),
    ] {
        ip("set_focus_mode", json!([mode]), ack_done(), vec![c(m)], Value::Null);
    }
    for on in [true, false] {
        ip("set_power", json!([on]), ack_done(), vec![c(Command::Power(on)); 4], Value::Null);
    }
    for z in [0u16, 0x4000, 0x6A80, 0x7AC0, 0xABCD] {
        let r = Reply::with_answer(A1, &Answer::ZoomPosition(z)).unwrap();
        ip("get_zoom_position", json!([]), vec![r], vec![q(Inquiry::ZoomPosition)], json!(z));
    }
    for (m, name) in [(FocusMode::Auto, "auto"), (FocusMode::Manual, "manual")] {
        let r = Reply::with_answer(A1, &Answer::FocusMode(m)).unwrap();
        ip("get_focus_mode", json!([]), vec![r], vec![q(Inquiry::FocusMode)], json!(name));
    }
    for (kind, socket, description) in [
        (ErrorKind::MessageLength, 0, "Message length error"),
        (ErrorKind::Syntax, 0, "Syntax error"),
        (ErrorKind::BufferFull, 0, "Command buffer full"),
        (ErrorKind::Cancelled, 1, "Command cancelled"),
        (ErrorKind::NoSocket, 2, "No socket"),
        (ErrorKind::NotExecutable, 1, "Command not executable"),
    ] {
        let r = reply(ReplyBody::Error { socket: sock(socket), kind });
        let exc = json!({"exception": "ViscaException", "status_code": kind.code(),
                         "description": description});
        ip("zoom", json!([3]), vec![r], vec![c(Command::ZoomTeleAt(sp(3)))], exc);
    }

    let mut py = |method, args: Value, replies, sends, result| {
        v.push(Case { lib: "pyvisca", method, args, replies, sends, result })
    };
    for s in 0i64..=7 {
        py("zoom_in", json!([s]), vec![], vec![c(Command::ZoomTeleAt(sp(s)))], Value::Null);
        py("zoom_out", json!([s]), vec![], vec![c(Command::ZoomWideAt(sp(s)))], Value::Null);
        py("focus_far", json!([s]), vec![], vec![c(Command::FocusFarAt(sp(s)))], Value::Null);
        py("focus_near", json!([s]), vec![], vec![c(Command::FocusNearAt(sp(s)))], Value::Null);
    }
    py("zoom_stop", json!([]), vec![], vec![c(Command::ZoomStop)], Value::Null);
    py("focus_stop", json!([]), vec![], vec![c(Command::FocusStop)], Value::Null);
    py("autofocus", json!([]), vec![], vec![c(Command::FocusAuto)], Value::Null);
    py("power", json!([1]), vec![], vec![c(Command::Power(true))], Value::Null);
    py("power", json!([0]), vec![], vec![c(Command::Power(false))], Value::Null);
    // pyvisca's "cancel" is IF_Clear.
    py("cancel", json!([]), vec![], vec![c(Command::IfClear)], Value::Null);
    for z in [0u16, 0x1234, 0x4000, 0x7AC0] {
        py("set_zoom", json!([z]), vec![], vec![c(Command::ZoomDirect(z))], Value::Null);
    }
    for z in [0u16, 0x4000, 0x6A80, 0x7AC0, 0xABCD] {
        let r = Reply::with_answer(A1, &Answer::ZoomPosition(z)).unwrap();
        py("get_zoom", json!([]), vec![r], vec![q(Inquiry::ZoomPosition)], json!(z));
    }
    for (on, result) in [(true, 1), (false, 0)] {
        let r = Reply::with_answer(A1, &Answer::Power(on)).unwrap();
        py("get_power", json!([]), vec![r], vec![q(Inquiry::Power)], json!(result));
    }
    v
}

#[test]
fn visca_over_ip_and_pyvisca_agree_with_podd() {
    let cases = cases();
    // Replies as podd encodes them: whole datagrams for VISCA over IP (the fake camera puts
    // the request's sequence number in), bare packets for the serial client.
    let spec = json!({
        "control_ack": hex(Datagram::control(0, Control::Ack).encode().as_bytes()),
        "cases": cases.iter().map(|c| json!({
            "lib": c.lib, "method": c.method, "args": c.args,
            "replies": c.replies.iter().map(|r| if c.lib == "visca_over_ip" {
                hex(Datagram::visca(0, Message::Reply(*r)).encode().as_bytes())
            } else {
                hex(r.encode().as_bytes())
            }).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cases.json");
    std::fs::write(&path, serde_json::to_vec(&spec).unwrap()).unwrap();
    let py = python();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/visca_pylibs.py");
    let out = Process::new(&py).arg(&script).arg(&path).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{} failed: {stderr}", script.display());
    let got: Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout} {stderr}"));

    let mut compared = [0usize; 2];
    let mut last_seq: Option<u32> = None;
    for (lib, k) in [("visca_over_ip", 0), ("pyvisca", 1)] {
        let runs = got[lib].as_array().unwrap();
        let mine: Vec<&Case> = cases.iter().filter(|c| c.lib == lib).collect();
        assert_eq!(runs.len(), mine.len(), "{lib}");
        for (run, case) in runs.iter().zip(mine) {
            let what = format!("{lib}.{}({})", case.method, case.args);
            assert_eq!(run["result"], case.result, "{what}: result");
            let mut sent: Vec<Vec<u8>> = run["sent"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| unhex(s.as_str().unwrap()))
                .collect();
            if lib == "visca_over_ip" {
                if case.method == "__init__" {
                    // The constructor's RESET: control command 01 (its sequence number, 1, is
                    // ignored by the camera).
                    let reset = ip::decode(&sent.remove(0)).unwrap();
                    assert_eq!(reset.payload, Payload::Control(Control::Reset), "{what}");
                    assert_eq!(reset.payload_type, PayloadType::Control);
                    last_seq = Some(reset.sequence);
                }
                assert_eq!(sent.len(), case.sends.len(), "{what}: {sent:02X?}");
                for (d, want) in sent.iter().zip(&case.sends) {
                    let dg = ip::decode(d).unwrap_or_else(|e| panic!("{what}: {e}: {d:02X?}"));
                    let seq = last_seq.unwrap().wrapping_add(1);
                    assert_eq!(dg.sequence, seq, "{what}: sequence");
                    last_seq = Some(seq);
                    // visca-over-ip sends everything as payload type 0100, inquiries too
                    // (Sony: 0110); podd's decoder takes any request type for a request.
                    assert_eq!(dg.payload_type, PayloadType::Command, "{what}");
                    let expect = Datagram {
                        payload_type: PayloadType::Command,
                        ..Datagram::visca(seq, Message::Request(*want))
                    };
                    assert_eq!(dg, expect, "{what}: {d:02X?}");
                    assert_eq!(expect.encode().as_bytes(), &d[..], "{what}");
                    if let RequestBody::Inquiry(_) = want.body {
                        let ours = Datagram::visca(seq, Message::Request(*want)).encode();
                        assert_eq!(&ours.as_bytes()[..2], &[0x01, 0x10]);
                        assert_eq!(&ours.as_bytes()[2..], &d[2..], "{what}");
                    }
                    compared[k] += 1;
                }
            } else {
                assert_eq!(sent.len(), case.sends.len(), "{what}: {sent:02X?}");
                for (p, want) in sent.iter().zip(&case.sends) {
                    assert_eq!(decode(p), Ok(Message::Request(*want)), "{what}: {p:02X?}");
                    assert_eq!(want.encode().as_bytes(), &p[..], "{what}");
                    compared[k] += 1;
                }
            }
        }
    }
    println!("compared {} visca-over-ip datagrams, {} pyvisca packets", compared[0], compared[1]);
    assert!(compared[0] > 60 && compared[1] > 40, "{compared:?}");
}
