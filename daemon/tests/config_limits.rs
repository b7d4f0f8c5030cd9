//! Issue 17's config limits: whatever number a configuration file holds, `--check` (here
//! `config::parse`, its in-process core) either refuses it by key and line, or the pipeline it
//! describes runs — it never panics or aborts. Every numeric key of both example files gets
//! extreme values (0, ±1, the integer limits, 2³²−1, ±1e300, ±inf, NaN, 1e-300) and a few
//! pseudo-random ones spread over 40 decades; every configuration that passes is built into a
//! pipeline and fed 3 s of podsim's tower-crane streams (with the test's overflow checks on).
#![allow(clippy::unwrap_used)]

use std::path::Path;

use podd::service::config::{self, ConfigError};
use toml::Value;

/// Every numeric leaf of `t`: its dotted key and value.
fn numeric_leaves(t: &toml::Table, prefix: &str, out: &mut Vec<(String, Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            Value::Integer(_) | Value::Float(_) => out.push((key, v.clone())),
            Value::Table(sub) => numeric_leaves(sub, &key, out),
            Value::Array(a)
                if a.iter().all(|x| matches!(x, Value::Integer(_) | Value::Float(_))) =>
            {
                out.push((key, v.clone()))
            }
            _ => {}
        }
    }
}

/// `t` with the value at dotted `key` replaced by `v` (each element of an array).
fn with_value(t: &toml::Table, key: &str, v: &Value) -> toml::Table {
    let mut t = t.clone();
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = &mut t;
    for p in &parts[..parts.len() - 1] {
        cur = cur.get_mut(*p).and_then(Value::as_table_mut).expect("table on the path");
    }
    let last = parts[parts.len() - 1];
    let new = match cur.get(last) {
        Some(Value::Array(a)) => Value::Array(vec![v.clone(); a.len()]),
        _ => v.clone(),
    };
    cur.insert(last.to_string(), new);
    t
}

fn extremes() -> Vec<Value> {
    let mut v = vec![
        Value::Integer(0),
        Value::Integer(1),
        Value::Integer(-1),
        Value::Integer(i64::MAX),
        Value::Integer(i64::MIN),
        Value::Integer(u32::MAX as i64),
        Value::Float(0.0),
        Value::Float(-1.0),
        Value::Float(1e300),
        Value::Float(-1e300),
        Value::Float(1e-300),
        Value::Float(f64::INFINITY),
        Value::Float(f64::NEG_INFINITY),
        Value::Float(f64::NAN),
    ];
    // Pseudo-random magnitudes over 1e-20 … 1e20, both signs, as floats and as integers.
    let mut r: u64 = 0x9E37_79B9_7F4A_7C15;
    for _ in 0..6 {
        r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let u = (r >> 11) as f64 / (1u64 << 53) as f64;
        let x = 10f64.powf(-20.0 + 40.0 * u) * if r & 1 == 0 { 1.0 } else { -1.0 };
        v.push(Value::Float(x));
        if x.abs() < 9e18 {
            v.push(Value::Integer(x as i64));
        }
    }
    v
}

#[test]
fn no_number_in_a_config_crashes_check_or_the_pipeline() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("emit");
    let world = podsim::world::World::new(podsim::scenario::Scenario::load("tower-crane").unwrap());
    podsim::emit::emit(world, 3_000_000_000, &dir).unwrap();
    let events = podd_rig::replay::load_emit_folder(&dir).unwrap();

    let (mut refused, mut ran, mut variants) = (0, 0, 0);
    for example in ["podd.example.toml", "podsim-rig.example.toml"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(example);
        let table: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
        let mut leaves = Vec::new();
        numeric_leaves(&table, "", &mut leaves);
        assert!(leaves.len() > 40, "{example}: {} numeric keys", leaves.len());
        for (key, _) in &leaves {
            for v in extremes() {
                variants += 1;
                let text = toml::to_string(&with_value(&table, key, &v)).unwrap();
                let c = match config::parse(&text, example) {
                    Ok(c) => c,
                    Err(ConfigError::Invalid { key: k, line, .. }) => {
                        assert!(line >= 1 && !k.is_empty(), "{key} = {v}: unlocated refusal");
                        refused += 1;
                        continue;
                    }
                    // A value of the wrong type or out of the type's range: refused by serde,
                    // with its key and line, as Invalid too; anything else is a bug.
                    Err(e) => panic!("{key} = {v}: {e}"),
                };
                let Ok(cfg) = podd::service::pipeline_config::from_config(&c) else {
                    panic!("{key} = {v}: --check passed, the camera does not build");
                };
                // The pipeline it describes runs on real streams without panicking.
                podd_rig::replay::replay_events(&events, &cfg)
                    .unwrap_or_else(|e| panic!("{key} = {v}: {e}"));
                ran += 1;
            }
        }
    }
    eprintln!("{variants} variants: {refused} refused by key and line, {ran} ran the pipeline");
    assert!(refused > variants / 3 && ran > 100, "{refused} refused, {ran} ran");
}
