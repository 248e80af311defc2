//! Replay: re-execute a recorded session in a fresh workbench and compare every outcome.
//!
//! Both sides are compared as `serde_json::Value`: the recorded side exactly as parsed from
//! the log, the recomputed side serialised from the new [`Outcome`]. serde_json writes the
//! shortest text that round-trips an f64 and (with `float_roundtrip`) parses it back to the
//! same bits, so Value equality is bit equality. Wall-clock figures are kept outside the
//! outcome (`wall_s` of the record), so they are never compared.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{ActionRecord, RecordedSession};
use crate::workbench::Workbench;

/// One action whose recomputed result differs from the recorded one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mismatch {
    /// 0-based action index.
    pub index: usize,
    /// Script line, if recorded.
    pub line: Option<usize>,
    /// The action as a command.
    pub command: String,
    /// Dotted path of the first differing field (`outcome.new`, `error.message`).
    pub path: String,
    /// The recorded value at that path (`null` if absent).
    pub recorded: Value,
    /// The recomputed value at that path (`null` if absent).
    pub recomputed: Value,
}

/// The result of [`verify`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerifyReport {
    /// The session id.
    pub session: String,
    /// Actions re-executed.
    pub actions: usize,
    /// Every action that differed (its first differing field), in order.
    pub mismatches: Vec<Mismatch>,
}

/// The recorded result of an action as one Value: `{"outcome": ..., "error": ...}`.
fn recorded_value(r: &ActionRecord) -> Value {
    serde_json::json!({
        "outcome": r.outcome.clone().unwrap_or(Value::Null),
        "error": r.error.as_ref().map(|e| serde_json::json!({
            "message": e.message, "bad_input": e.bad_input
        })).unwrap_or(Value::Null),
    })
}

/// The first place where `a` and `b` differ, as (path, a's value, b's value).
pub fn first_difference(path: &str, a: &Value, b: &Value) -> Option<(String, Value, Value)> {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let (va, vb) = (
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                );
                if x.contains_key(k) != y.contains_key(k) {
                    return Some((join(k), va.clone(), vb.clone()));
                }
                if let Some(d) = first_difference(&join(k), va, vb) {
                    return Some(d);
                }
            }
            None
        }
        (Value::Array(x), Value::Array(y)) => {
            for i in 0..x.len().max(y.len()) {
                let p = format!("{path}[{i}]");
                match (x.get(i), y.get(i)) {
                    (Some(va), Some(vb)) => {
                        if let Some(d) = first_difference(&p, va, vb) {
                            return Some(d);
                        }
                    }
                    (va, vb) => {
                        return Some((
                            p,
                            va.cloned().unwrap_or(Value::Null),
                            vb.cloned().unwrap_or(Value::Null),
                        ));
                    }
                }
            }
            None
        }
        _ if a == b => None,
        _ => Some((path.to_string(), a.clone(), b.clone())),
    }
}

/// Re-execute `session`'s actions from its manifest's seed in a fresh workbench and compare
/// every result with the recorded one. `on_action` is called before each action (progress).
/// Artifacts are recomputed in memory and compared through the hashes in the outcomes; nothing
/// is written.
pub fn verify(
    session: &RecordedSession,
    on_action: &mut dyn FnMut(usize, &ActionRecord),
) -> VerifyReport {
    let mut wb = Workbench::new(session.manifest.seed);
    let mut mismatches = Vec::new();
    for r in &session.records {
        on_action(r.index, r);
        let result = wb.apply(r.action.clone());
        let _ = wb.take_artifacts();
        let recomputed = match &result {
            Ok(o) => serde_json::json!({
                "outcome": serde_json::to_value(o).unwrap_or_else(|e| Value::String(format!("unserialisable: {e}"))),
                "error": Value::Null,
            }),
            Err(e) => serde_json::json!({
                "outcome": Value::Null,
                "error": {"message": e.to_string(), "bad_input": e.is_bad_input()},
            }),
        };
        if let Some((path, recorded, recomputed)) =
            first_difference("", &recorded_value(r), &recomputed)
        {
            mismatches.push(Mismatch {
                index: r.index,
                line: r.line,
                command: r.command.clone(),
                path,
                recorded,
                recomputed,
            });
        }
    }
    VerifyReport {
        session: session.id.clone(),
        actions: session.records.len(),
        mismatches,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn first_difference_finds_the_path() {
        let a = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2, 3]}});
        assert_eq!(first_difference("", &a, &a.clone()), None);
        let b =
            json!({"outcome": {"kind": "param_set", "new": 60.000000000000014, "xs": [1, 2, 3]}});
        let (p, ra, rb) = first_difference("", &a, &b).unwrap();
        assert_eq!(p, "outcome.new");
        assert_eq!((ra, rb), (json!(60.0), json!(60.000000000000014)));
        let c = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2]}});
        let (p, ra, rb) = first_difference("", &a, &c).unwrap();
        assert_eq!(
            (p.as_str(), ra, rb),
            ("outcome.xs[2]", json!(3), Value::Null)
        );
        let d = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2, 3], "extra": 1}});
        assert_eq!(first_difference("", &a, &d).unwrap().0, "outcome.extra");
    }

    #[test]
    fn json_text_round_trips_f64_bits() {
        // Values whose shortest decimal has 17 digits: the parser must give back the same bits.
        let mut x = 0.1f64;
        for i in 0..2000 {
            x = (x * 1.000_000_119 + (i as f64).sqrt() * 1e-7).fract() + 1e-300 * i as f64;
            let v = serde_json::to_value(x).unwrap();
            let text = serde_json::to_string(&v).unwrap();
            let back: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(back.as_f64().unwrap().to_bits(), x.to_bits(), "{text}");
            assert_eq!(back, v);
        }
    }
}
