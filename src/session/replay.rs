//! Replay: re-execute a recorded session in a fresh workbench and compare every outcome.
//!
//! Both sides are compared as `serde_json::Value`: the recorded side exactly as parsed from
//! the log, the recomputed side serialised from the new [`crate::workbench::Outcome`].
//! serde_json writes the shortest text that round-trips an f64 and (with `float_roundtrip`)
//! parses it back to the same bits, so Value equality is bit equality. Wall-clock figures are
//! kept outside the outcome (`wall_s` of the record), so they are never compared; the one
//! exception, the generalization run's `timings` (where its time went, kept in the outcome so
//! that a session shows it), is removed from both sides before the comparison
//! ([`without_wall_clock`]).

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
    /// The verification was cancelled after `actions` of the session's actions.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cancelled: bool,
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

/// `v` (`{"outcome": ..., "error": ...}`) without the wall-clock figures an outcome carries:
/// the `timings` of a `generalized` outcome.
pub fn without_wall_clock(mut v: Value) -> Value {
    if let Some(o) = v.get_mut("outcome").and_then(Value::as_object_mut)
        && o.get("kind").and_then(Value::as_str) == Some("generalized")
    {
        o.remove("timings");
    }
    v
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
    verify_until(
        session,
        &std::sync::atomic::AtomicBool::new(false),
        on_action,
    )
}

/// [`verify`], stopping before the next action once `cancel` is set (the report says how
/// many actions it checked and that it was cancelled).
pub fn verify_until(
    session: &RecordedSession,
    cancel: &std::sync::atomic::AtomicBool,
    on_action: &mut dyn FnMut(usize, &ActionRecord),
) -> VerifyReport {
    let mut wb = Workbench::new(session.manifest.seed);
    let mut mismatches = Vec::new();
    let mut actions = 0;
    for r in &session.records {
        if cancel.load(std::sync::atomic::Ordering::Relaxed) {
            return VerifyReport {
                session: session.id.clone(),
                actions,
                mismatches,
                cancelled: true,
            };
        }
        actions += 1;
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
        if let Some((path, recorded, recomputed)) = first_difference(
            "",
            &without_wall_clock(recorded_value(r)),
            &without_wall_clock(recomputed),
        ) {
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
        actions,
        mismatches,
        cancelled: false,
    }
}
