//! The command language: one [`Action`] per line, shared by the TUI prompt and scripts.
//!
//! ```text
//! # a comment; blank lines are ignored, and so is everything after `#`
//! task peg                       # built-in name, or a path to a task.toml
//! start hard
//! set kp 60
//! assert new == 60               # fields of the latest outcome: ==, !=, <, <=, >, >=
//! assert success                 # a boolean field that must be true
//! save
//! help
//! ```
//!
//! Command names and parameter names are case-insensitive. Errors name the line, the token,
//! and what was expected there.

use super::params::Method;
use super::{
    Action, AssertExpr, CmpOp, FixedStartsJob, GeneralizeJob, Literal, PARAMS, ParamKind,
    WorkbenchError, param_info,
};
use crate::task::BUILTIN_TASKS;

/// One command of the language.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandInfo {
    /// The command word.
    pub name: &'static str,
    /// The usage line (`set PARAM VALUE`).
    pub usage: &'static str,
    /// What it does.
    pub doc: &'static str,
}

/// Every command, in the order `help` lists them.
pub const COMMANDS: &[CommandInfo] = &[
    CommandInfo {
        name: "task",
        usage: "task NAME|PATH",
        doc: "load and validate a task: a built-in name (peg, gear, u_shape) or a path to a task.toml; kp, kd, horizon and noise come from it",
    },
    CommandInfo {
        name: "start",
        usage: "start NAME",
        doc: "choose one of the task's named starts (easy, hard, ...)",
    },
    CommandInfo {
        name: "set",
        usage: "set PARAM VALUE",
        doc: "change a parameter (see the parameter table; the value is checked against its range)",
    },
    CommandInfo {
        name: "assert",
        usage: "assert FIELD [==|!=|<|<=|>|>= VALUE]",
        doc: "check a numeric or boolean field of the latest outcome; a bare FIELD must be true; a failure makes `fitbench run` exit 1",
    },
    CommandInfo {
        name: "save",
        usage: "save [NAME]",
        doc: "write the current task and parameters as an artifact of the session (artifacts/NAME.json)",
    },
    CommandInfo {
        name: "plan",
        usage: "plan",
        doc: "plan from the chosen start (easy if none) to the goal against an estimate of the fixed part drawn from the seed; makes the reference the controllers track",
    },
    CommandInfo {
        name: "ilqg",
        usage: "ilqg N",
        doc: "run N iterations of iLQG policy search on the current plan (method, samples, kl_step, alpha from the parameters); repeated calls continue the same training",
    },
    CommandInfo {
        name: "train",
        usage: "train [METHOD] [N]",
        doc: "train from scratch on the current plan (planning first if there is none) until the noise-free rollout succeeds or N iterations ran (default: the method and max_iterations parameters); mp-pd runs the 1 kHz PD baseline once",
    },
    CommandInfo {
        name: "eval",
        usage: "eval",
        doc: "the noise-free rollout of the current controller (the method's first controller if nothing was trained yet): success, final distance, depth, distance over time",
    },
    CommandInfo {
        name: "experiment",
        usage: "experiment fixed-starts [tasks=a,b] [methods=m,n] [trials=N] [iterations=N] [shard=I/N]",
        doc: "the paper's Tables I and II: N independent trials (default 5) of each method (default mp-ilqg,ilqg,mp-pd) from each start of each task (default peg,gear,u_shape), at most `iterations` each (default 20); `shard=I/N` runs the I-th of N shares of the trials (for a cluster; `fitbench merge` puts them together)",
    },
    CommandInfo {
        name: "generalize",
        usage: "generalize [train=N] [test=N] [policy=attention|mlp|both] [shard=I/N | teachers=DIR]",
        doc: "the paper's Table III on the current task: iLQG on N training placements (default 10), cloning into the network, then its noise-free rollout from every training and test placement (default 20 test); policy attention (default), mlp or both; iterations from max_iterations; `shard=I/N` trains only the I-th of N shares of the teachers (training and auxiliary placements, for a cluster), `teachers=DIR` clones from the teachers of the shard files in DIR instead of training any",
    },
    CommandInfo {
        name: "help",
        usage: "help",
        doc: "list the commands and the parameters",
    },
];

/// One parsed line of a script.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptLine {
    /// 1-based line number.
    pub line: usize,
    /// The line's text without its comment, trimmed.
    pub text: String,
    /// The action.
    pub action: Action,
}

fn err(line: usize, token: &str, expected: impl Into<String>) -> WorkbenchError {
    WorkbenchError::Parse {
        line,
        token: token.to_string(),
        expected: expected.into(),
    }
}

/// Word `o` of line `line` split at its first `=` into key and value, or the error that
/// `expected` was expected there.
fn key_value<'a>(
    line: usize,
    o: &'a str,
    expected: &str,
) -> Result<(&'a str, &'a str), WorkbenchError> {
    o.split_once('=').ok_or_else(|| err(line, o, expected))
}

fn command_names() -> String {
    COMMANDS
        .iter()
        .map(|c| c.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The line without its comment, trimmed.
fn strip(text: &str) -> &str {
    match text.find('#') {
        Some(i) => text[..i].trim(),
        None => text.trim(),
    }
}

/// The usage line of command `name` (empty for an unknown one).
fn usage(name: &str) -> &'static str {
    COMMANDS
        .iter()
        .find(|c| c.name == name)
        .map(|c| c.usage)
        .unwrap_or("")
}

/// One command line split into its words: its number, the line without its comment, and the
/// words after the command.
struct Words<'a> {
    line: usize,
    body: &'a str,
    args: Vec<&'a str>,
}

/// Parse one line (number `line`, 1-based). `Ok(None)` for a blank or comment line.
pub fn parse_line(line: usize, text: &str) -> Result<Option<Action>, WorkbenchError> {
    let body = strip(text);
    if body.is_empty() {
        return Ok(None);
    }
    let (word, rest) = match body.split_once(char::is_whitespace) {
        Some((w, r)) => (w, r.trim()),
        None => (body, ""),
    };
    let args: Vec<&str> = rest.split_whitespace().collect();
    let cmd = word.to_ascii_lowercase();
    let w = Words {
        line,
        body,
        args: args.clone(),
    };
    let action = match cmd.as_str() {
        "task" => {
            if rest.is_empty() {
                return Err(err(
                    line,
                    body,
                    format!(
                        "a task after `task`: a built-in name ({}) or a path to a task.toml",
                        BUILTIN_TASKS.join(", ")
                    ),
                ));
            }
            // The rest of the line, so paths with spaces work.
            Action::LoadTask {
                task: rest.to_string(),
            }
        }
        "start" => match args.as_slice() {
            [name] => Action::SetStart {
                start: name.to_string(),
            },
            [] => {
                return Err(err(
                    line,
                    body,
                    "a start name: `start NAME` (easy, hard, ...)",
                ));
            }
            [_, extra, ..] => {
                return Err(err(
                    line,
                    extra,
                    "the end of the line: `start NAME` takes one name",
                ));
            }
        },
        "set" => parse_set(&w)?,
        "assert" => Action::Assert {
            expr: parse_assert(line, rest)?,
        },
        "save" => parse_save(&w)?,
        "ilqg" => match args.as_slice() {
            [n] => match n.parse::<u64>() {
                Ok(v) if (1..=1000).contains(&v) => Action::ilqg(v),
                _ => {
                    return Err(err(
                        line,
                        n,
                        "a number of iterations from 1 to 1000: `ilqg N`",
                    ));
                }
            },
            [] => return Err(err(line, body, "a number of iterations: `ilqg N`")),
            [_, extra, ..] => return Err(err(line, extra, "the end of the line: `ilqg N`")),
        },
        "train" => parse_train(&w)?,
        "eval" => match args.as_slice() {
            [] => Action::Eval,
            [extra, ..] => return Err(err(line, extra, "the end of the line: `eval`")),
        },
        "experiment" => parse_experiment(&w)?,
        "generalize" => parse_generalize(&w)?,
        "plan" => match args.as_slice() {
            [] => Action::Plan,
            [extra, ..] => {
                return Err(err(
                    line,
                    extra,
                    "the end of the line: `plan` takes no arguments (choose the start with `start NAME`, the seed with `set seed N`)",
                ));
            }
        },
        "help" => match args.as_slice() {
            [] => Action::Help,
            [extra, ..] => return Err(err(line, extra, "the end of the line: `help`")),
        },
        _ => {
            return Err(err(
                line,
                word,
                format!("a command: {} (`help` lists them)", command_names()),
            ));
        }
    };
    Ok(Some(action))
}

/// `set PARAM VALUE`: the words after the command on line `w.line`.
fn parse_set(w: &Words<'_>) -> Result<Action, WorkbenchError> {
    let (line, body, args) = (w.line, w.body, &w.args);
    Ok(match args.as_slice() {
        [name, value] => {
            let info = param_info(name).map_err(|_| {
                err(
                    line,
                    name,
                    format!(
                        "a parameter name: {}",
                        PARAMS.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
                    ),
                )
            })?;
            let v = info.parse_value(value).map_err(|e| {
                err(
                    line,
                    value,
                    format!(
                        "a value of `{}` in {} ({}): {e}",
                        info.name,
                        info.range(),
                        info.unit
                    ),
                )
            })?;
            Action::SetParam {
                name: info.name.to_string(),
                value: v,
            }
        }
        [_, _, extra, ..] => {
            return Err(err(line, extra, "the end of the line: `set PARAM VALUE`"));
        }
        _ => return Err(err(line, body, format!("`{}`", usage("set")))),
    })
}

/// `save [NAME]`: the words after the command on line `w.line`.
fn parse_save(w: &Words<'_>) -> Result<Action, WorkbenchError> {
    let (line, args) = (w.line, &w.args);
    Ok(match args.as_slice() {
        [] => Action::SaveArtifact { name: None },
        [name] => {
            let ok = name.len() <= 64
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !ok {
                return Err(err(
                    line,
                    name,
                    "an artifact name of 1 to 64 letters, digits, `-` or `_`",
                ));
            }
            Action::SaveArtifact {
                name: Some(name.to_string()),
            }
        }
        [_, extra, ..] => {
            return Err(err(line, extra, "the end of the line: `save [NAME]`"));
        }
    })
}

/// `train [METHOD] [N]`: the words after the command on line `w.line`.
fn parse_train(w: &Words<'_>) -> Result<Action, WorkbenchError> {
    let (line, args) = (w.line, &w.args);
    let mut method = None;
    let mut iterations = None;
    for a in args {
        if let Ok(v) = a.parse::<u64>() {
            if iterations.is_some() || !(1..=1000).contains(&v) {
                return Err(err(
                    line,
                    a,
                    "one number of iterations from 1 to 1000: `train [METHOD] [N]`",
                ));
            }
            iterations = Some(v);
        } else if let Some(m) = Method::parse(&a.to_ascii_lowercase()) {
            if method.is_some() {
                return Err(err(line, a, "one method: `train [METHOD] [N]`"));
            }
            method = Some(m);
        } else {
            return Err(err(
                line,
                a,
                format!(
                    "a method ({}) or a number of iterations: `train [METHOD] [N]`",
                    Method::NAMES.join(", ")
                ),
            ));
        }
    }
    Ok(Action::train(method, iterations))
}

/// `experiment fixed-starts [KEY=VALUE...]`: the words after the command on line `w.line`.
fn parse_experiment(w: &Words<'_>) -> Result<Action, WorkbenchError> {
    let (line, body, args) = (w.line, w.body, &w.args);
    Ok(match args.split_first() {
        Some((kind, opts)) if kind.eq_ignore_ascii_case("fixed-starts") => {
            let mut job = FixedStartsJob {
                tasks: vec!["peg".into(), "gear".into(), "u_shape".into()],
                methods: vec![Method::MpIlqg, Method::Ilqg, Method::MpPd],
                trials: 5,
                iterations: 20,
                shard: None,
            };
            for o in opts {
                let (k, v) = key_value(
                    line,
                    o,
                    "KEY=VALUE (tasks, methods, trials, iterations, shard)",
                )?;
                match k {
                    "tasks" => {
                        job.tasks = v
                            .split(',')
                            .filter(|t| !t.is_empty())
                            .map(String::from)
                            .collect();
                        if job.tasks.is_empty() {
                            return Err(err(line, o, "tasks=NAME[,NAME...]"));
                        }
                    }
                    "methods" => {
                        job.methods = Method::parse_list(v).map_err(|e| err(line, o, e))?;
                        if job.methods.is_empty() {
                            return Err(err(line, o, "methods=METHOD[,METHOD...]"));
                        }
                    }
                    "trials" | "iterations" => {
                        let n = v.parse::<u64>().ok().filter(|n| (1..=1000).contains(n));
                        let Some(n) = n else {
                            return Err(err(line, o, format!("{k}=N with N from 1 to 1000")));
                        };
                        if k == "trials" {
                            job.trials = n;
                        } else {
                            job.iterations = n;
                        }
                    }
                    "shard" => {
                        job.shard =
                            Some(crate::experiment::Shard::parse(v).map_err(|e| err(line, o, e))?);
                    }
                    _ => {
                        return Err(err(
                            line,
                            k,
                            "one of tasks, methods, trials, iterations, shard",
                        ));
                    }
                }
            }
            Action::FixedStarts(job)
        }
        Some((kind, _)) => {
            return Err(err(line, kind, "an experiment: fixed-starts"));
        }
        None => return Err(err(line, body, format!("`{}`", usage("experiment")))),
    })
}

/// `generalize [KEY=VALUE...]`: the words after the command on line `w.line`.
fn parse_generalize(w: &Words<'_>) -> Result<Action, WorkbenchError> {
    let (line, args) = (w.line, &w.args);
    let (mut train, mut test) = (10u64, 20u64);
    let mut policy = "attention".to_string();
    let (mut shard, mut teachers) = (None, None);
    for o in args {
        let (k, v) = key_value(
            line,
            o,
            "train=N, test=N, policy=attention|mlp|both, shard=I/N or teachers=DIR",
        )?;
        match k {
            "train" | "test" => {
                let n = v.parse::<u64>().ok().filter(|n| *n <= 1000);
                let n = match (k, n) {
                    ("train", Some(0)) | (_, None) => {
                        return Err(err(
                            line,
                            o,
                            format!("{k}=N with N from {} to 1000", u64::from(k == "train")),
                        ));
                    }
                    (_, Some(n)) => n,
                };
                if k == "train" {
                    train = n;
                } else {
                    test = n;
                }
            }
            "policy" => {
                if crate::experiment::generalize::parse_policies(v).is_none() {
                    return Err(err(line, o, "policy=attention, policy=mlp or policy=both"));
                }
                policy = v.to_string();
            }
            "shard" => {
                shard = Some(crate::experiment::Shard::parse(v).map_err(|e| err(line, o, e))?);
            }
            "teachers" if !v.is_empty() => teachers = Some(v.to_string()),
            _ => {
                return Err(err(
                    line,
                    k,
                    "one of train, test, policy, shard, teachers (teachers=DIR)",
                ));
            }
        }
    }
    if shard.is_some() && teachers.is_some() {
        return Err(err(
            line,
            "teachers",
            "shard=I/N trains a share of the teachers, teachers=DIR merges them: give one",
        ));
    }
    Ok(Action::Generalize(GeneralizeJob {
        shard,
        teachers,
        ..GeneralizeJob::new(train, test, policy)
    }))
}

fn is_field_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '[' | ']')
}

/// Parse the expression of `assert EXPR`.
pub fn parse_assert(line: usize, rest: &str) -> Result<AssertExpr, WorkbenchError> {
    let rest = rest.trim();
    if rest.is_empty() {
        return Err(err(
            line,
            "assert",
            "an expression: `assert FIELD` or `assert FIELD OP VALUE` (OP one of ==, !=, <, <=, >, >=)",
        ));
    }
    let op_at = rest.find(['=', '!', '<', '>']);
    let (field, cmp) = match op_at {
        None => (rest, None),
        Some(i) => {
            let tail = &rest[i..];
            let Some(op) = CmpOp::ALL
                .into_iter()
                .find(|op| tail.starts_with(op.symbol()))
            else {
                let tok = tail.split_whitespace().next().unwrap_or(tail);
                return Err(err(line, tok, "a comparison: ==, !=, <, <=, >, >="));
            };
            let value_text = tail[op.symbol().len()..].trim();
            let value = match value_text {
                "" => {
                    return Err(err(
                        line,
                        rest,
                        format!("a value after `{}`: a number, true or false", op.symbol()),
                    ));
                }
                "true" => Literal::Bool(true),
                "false" => Literal::Bool(false),
                t => match t.parse::<f64>() {
                    Ok(x) if x.is_finite() => Literal::Number(x),
                    _ => return Err(err(line, t, "a finite number, true or false")),
                },
            };
            (rest[..i].trim(), Some((op, value)))
        }
    };
    if field.is_empty() {
        return Err(err(line, rest, "a field name before the comparison"));
    }
    if let Some(bad) = field.split_whitespace().nth(1) {
        return Err(err(
            line,
            bad,
            "a comparison (==, !=, <, <=, >, >=) or the end of the line after the field",
        ));
    }
    if !field.chars().all(is_field_char) {
        return Err(err(
            line,
            field,
            "a field name (letters, digits, `_`, dotted paths like params.kp)",
        ));
    }
    Ok(AssertExpr {
        field: field.to_string(),
        cmp,
    })
}

/// Parse a whole script; stops at the first bad line.
pub fn parse_script(text: &str) -> Result<Vec<ScriptLine>, WorkbenchError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        if let Some(action) = parse_line(i + 1, raw)? {
            out.push(ScriptLine {
                line: i + 1,
                text: strip(raw).to_string(),
                action,
            });
        }
    }
    Ok(out)
}

/// Completions of a partly typed prompt line, as whole lines, sorted (for the TUI's Tab).
pub fn complete(prefix: &str) -> Vec<String> {
    let lead = prefix.trim_start();
    let mut out: Vec<String> = Vec::new();
    match lead.split_once(char::is_whitespace) {
        None => {
            let w = lead.to_ascii_lowercase();
            for c in COMMANDS {
                if c.name.starts_with(&w) {
                    out.push(if c.name == "help" || c.name == "save" {
                        c.name.to_string()
                    } else {
                        format!("{} ", c.name)
                    });
                }
            }
        }
        Some((cmd, rest)) => {
            let cmd = cmd.to_ascii_lowercase();
            let rest = rest.trim_start();
            match cmd.as_str() {
                "task" => {
                    for t in BUILTIN_TASKS {
                        if t.starts_with(rest) {
                            out.push(format!("task {t}"));
                        }
                    }
                }
                "set" => match rest.split_once(char::is_whitespace) {
                    None => {
                        let w = rest.to_ascii_lowercase();
                        for p in PARAMS {
                            if p.name.starts_with(&w) {
                                out.push(format!("set {} ", p.name));
                            }
                        }
                    }
                    Some((name, value)) => {
                        if let Ok(info) = param_info(name)
                            && let ParamKind::Choice { choices, .. } = info.kind
                        {
                            let value = value.trim_start();
                            for c in choices {
                                if c.starts_with(value) {
                                    out.push(format!("set {} {c}", info.name));
                                }
                            }
                        }
                    }
                },
                _ => {}
            }
        }
    }
    out.sort();
    out
}
