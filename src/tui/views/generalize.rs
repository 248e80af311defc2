//! The Generalize screen: the run's settings, its phases, the placements' map and Table III.

use super::*;

use crossterm::event::{KeyCode, KeyEvent};

use crate::tui::state::{UiCommand, value_prompt_key};
use crate::workbench::{Action, ParamValue};

/// The Generalize screen's editor: the run it describes and its selected row.
#[derive(Debug, Clone, Default)]
pub struct GeneralizeState {
    /// The generalization run as the editor shows it: `train`, `test` and `policy` are the
    /// editor's own (they become the `generalize` action's arguments when `g` issues it); the
    /// application mirrors `task`, `seed` and `max_iterations` from the workbench (with the
    /// queued `set`s applied).
    pub setup: GeneralizeSetup,
    /// The selected row (an index into [`generalize_rows`]; default 0, the task).
    pub sel: usize,
}

/// The Generalize screen's editor as the view draws it.
pub struct GeneralizeEditor<'a> {
    /// The run's parameters (train, test, policy; the workbench's task, seed, iterations).
    pub setup: &'a GeneralizeSetup,
    /// The selected row (an index into [`generalize_rows`]).
    pub sel: usize,
    /// The value being typed for the selected row, if one is.
    pub editing: Option<&'a Input>,
}

/// The phases of a generalization run in order, as its progress names them.
/// (`gps` runs only with `set gps_rounds N`, N > 0; `dagger` unless `set dagger 0`.)
pub const GENERALIZE_PHASES: [&str; 7] = [
    "placements",
    "ilqg",
    "pretrain",
    "cloning",
    "gps",
    "dagger",
    "evaluation",
];

/// The Generalize screen: on the left the run's editor and, while it runs, a gauge of the
/// current phase and the phases done; on the right a top-down map of the placements coloured
/// by split and outcome, and the results table like the paper's Table III. `job` is the
/// running `generalize` action and its latest progress.
pub fn render_generalize(
    frame: &mut Frame,
    area: Rect,
    ed: &GeneralizeEditor,
    data: Option<&GeneralizeData>,
    job: Option<&(String, Option<Progress>)>,
) {
    let left_w = (area.width * 2 / 5).clamp(30.min(area.width), 48);
    let [left, right] =
        Layout::horizontal([Constraint::Length(left_w), Constraint::Min(0)]).areas(area);
    let rows = generalize_rows();
    let table_h = (rows.len() as u16 + 3).min(left.height);
    let [editor, rest] =
        Layout::vertical([Constraint::Length(table_h), Constraint::Min(0)]).areas(left);
    render_generalize_editor(frame, editor, ed);

    let dim = Style::new().fg(Color::DarkGray);
    let sel = ed.sel.min(rows.len() - 1);
    let p = rows[sel];
    let doc = vec![
        Line::from(vec![
            Span::styled(p.name, Style::new().fg(ACCENT).add_modifier(Modifier::BOLD)),
            Span::raw(format!(" in {}", compact_range(p))),
        ]),
        Line::styled(p.doc, dim),
    ];
    // The selected row's help shrinks first on a small screen, so that the run's phases
    // keep their lines.
    let doc_h = match rest.height {
        14.. => 5,
        13 => 3,
        _ => 2,
    }
    .min(rest.height);
    let [doc_area, run_area] =
        Layout::vertical([Constraint::Length(doc_h), Constraint::Min(0)]).areas(rest);
    frame.render_widget(Paragraph::new(doc).wrap(Wrap { trim: true }), doc_area);
    render_generalize_run(frame, run_area, ed.setup, data, job);
    render_generalize_results(frame, right, data);
}

/// The rows of the run's editor: name, value (the typed text while editing), unit and range.
fn render_generalize_editor(frame: &mut Frame, area: Rect, ed: &GeneralizeEditor) {
    let rows = generalize_rows();
    let sel = ed.sel.min(rows.len() - 1);
    let wide = area.width >= 44;
    let s = ed.setup;
    let value = |name: &str| match name {
        "task" => s.task.clone(),
        "train" => s.train.to_string(),
        "test" => s.test.to_string(),
        "policy" => s.policy.clone(),
        "seed" => s.seed.to_string(),
        "max_iterations" => s.max_iterations.to_string(),
        "pretrain" => s.pretrain.to_string(),
        "pretrain_goals" => s.pretrain_goals.clone(),
        "dagger" => s.dagger.to_string(),
        _ => String::new(),
    };
    let table_rows = rows.iter().enumerate().map(|(i, p)| {
        let v = match ed.editing {
            Some(input) if i == sel => Cell::from(format!("{}▏", input.value()))
                .style(Style::new().fg(Color::Black).bg(START)),
            _ => Cell::from(value(p.name)),
        };
        let mut cells = vec![Cell::from(p.name), v];
        if wide {
            cells.push(Cell::from(p.unit).style(Style::new().fg(Color::DarkGray)));
        }
        Row::new(cells)
    });
    let mut widths = vec![Constraint::Length(14), Constraint::Min(8)];
    let mut header = vec!["run", "value"];
    if wide {
        widths.push(Constraint::Length(10));
        header.push("unit");
    }
    let title = if area.width >= 40 {
        " generalization run (Enter edits, ←→ steps) "
    } else {
        " generalization run "
    };
    render_editor(
        frame,
        area,
        Table::new(table_rows, widths),
        (header, sel),
        title,
    );
}

/// The run's state: while it runs, the current phase's gauge and the phases done; else the
/// command `g` issues and the latest run's teachers.
fn render_generalize_run(
    frame: &mut Frame,
    area: Rect,
    setup: &GeneralizeSetup,
    data: Option<&GeneralizeData>,
    job: Option<&(String, Option<Progress>)>,
) {
    if area.height < 3 {
        return;
    }
    let dim = Style::new().fg(Color::DarkGray);
    let block = Block::bordered().title(" run ");
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let mut lines = Vec::new();
    match job {
        Some((action, progress)) => {
            lines.push(Line::styled(
                format!("▶ {action}"),
                Style::new().fg(START).add_modifier(Modifier::BOLD),
            ));
            let current = progress
                .as_ref()
                .and_then(|p| GENERALIZE_PHASES.iter().position(|x| *x == p.phase));
            let [head, gauge, rest] = Layout::vertical([
                Constraint::Length(1),
                Constraint::Length(1),
                Constraint::Min(0),
            ])
            .areas(inner);
            frame.render_widget(Paragraph::new(lines), head);
            let (ratio, label) = match progress {
                Some(p) => (
                    if p.total == 0 {
                        0.0
                    } else {
                        (p.done as f64 / p.total as f64).clamp(0.0, 1.0)
                    },
                    format!("{} {}/{}", p.phase, p.done, p.total),
                ),
                None => (0.0, "starting".to_string()),
            };
            frame.render_widget(
                Gauge::default()
                    .gauge_style(Style::new().fg(ACCENT).bg(Color::DarkGray))
                    .use_unicode(true)
                    .ratio(ratio)
                    .label(label),
                gauge,
            );
            // The two optional phases (`gps`, `dagger`) share a line, so the list keeps to
            // six lines on the smallest screen.
            let mark = |i: usize, ph: &'static str| -> Vec<Span<'static>> {
                match current {
                    Some(c) if i < c => {
                        vec![Span::styled("✓ ", Style::new().fg(GOAL)), Span::raw(ph)]
                    }
                    Some(c) if i == c => vec![
                        Span::styled("▶ ", Style::new().fg(START)),
                        Span::styled(ph, Style::new().add_modifier(Modifier::BOLD)),
                    ],
                    _ => vec![Span::styled(format!("· {ph}"), dim)],
                }
            };
            let mut more: Vec<Line> = Vec::with_capacity(GENERALIZE_PHASES.len());
            let mut i = 0;
            while i < GENERALIZE_PHASES.len() {
                let ph = GENERALIZE_PHASES[i];
                let mut spans = mark(i, ph);
                if ph == "gps" && GENERALIZE_PHASES.get(i + 1) == Some(&"dagger") {
                    spans.push(Span::raw("  "));
                    spans.extend(mark(i + 1, "dagger"));
                    i += 1;
                }
                more.push(Line::from(spans));
                i += 1;
            }
            if let Some(p) = progress
                && !p.message.is_empty()
            {
                more.push(Line::styled(p.message.clone(), dim));
            }
            frame.render_widget(Paragraph::new(more).wrap(Wrap { trim: true }), rest);
            return;
        }
        None => {
            lines.push(Line::from(vec![
                Span::styled("g ", Style::new().fg(ACCENT)),
                Span::raw(format!(
                    "generalize train={} test={} policy={}",
                    setup.train, setup.test, setup.policy
                )),
            ]));
            match data {
                Some(d) => {
                    let noisy = match d.teacher_rollouts {
                        (_, 0) => String::new(),
                        (s, n) => format!(", {s}/{n} of their noisy rollouts"),
                    };
                    let text = if d.cancelled {
                        let n = d.placements.iter().filter(|p| p.split == Split::Train).count();
                        format!(
                            "latest run, cancelled with {} of its {n} teachers trained (no network): {} of them inserted{noisy}; {} unreachable draws redrawn",
                            d.teacher.1, d.teacher.0, d.rejected
                        )
                    } else {
                        format!(
                            "latest run: {}/{} teachers inserted (iLQG on the training placements){noisy}; {} unreachable draws redrawn",
                            d.teacher.0, d.teacher.1, d.rejected
                        )
                    };
                    lines.push(Line::raw(text));
                }
                None => lines.push(Line::styled(
                    "iLQG on the training placements, cloning into the network, then one noise-free rollout from every placement",
                    dim,
                )),
            }
        }
    }
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), inner);
}

/// The map of the placements and Table III (the Generalize screen's right side; an opened
/// session draws a recorded run with it too).
pub fn render_generalize_results(frame: &mut Frame, area: Rect, data: Option<&GeneralizeData>) {
    let results_h = (data.map_or(1, |d| d.results.len().max(1)) as u16 + 3).min(area.height / 2);
    let [map, results] =
        Layout::vertical([Constraint::Min(3), Constraint::Length(results_h)]).areas(area);
    let dim = Style::new().fg(Color::DarkGray);

    // The map: x, y of every placement on the table, train ■ (□ where its iLQG teacher
    // failed: the network had no success to copy there) and test ●, green a success, red a
    // failure, grey not run yet; the rectangle they were drawn from.
    let placements = data.map_or(&[][..], |d| &d.placements[..]);
    let rect = data.and_then(|d| d.rect);
    if placements.is_empty() && rect.is_none() {
        frame.render_widget(
            Paragraph::new(Span::styled("no placements yet: a run draws them (g)", dim))
                .block(Block::bordered().title(" placements, top-down (x, y) ")),
            map,
        );
    } else {
        let xs = placements
            .iter()
            .map(|p| p.x)
            .chain(rect.iter().flat_map(|r| r[0]));
        let ys = placements
            .iter()
            .map(|p| p.y)
            .chain(rect.iter().flat_map(|r| r[1]));
        let (xlo, xhi) = range(xs);
        let (ylo, yhi) = range(ys);
        let (cx, cy) = ((xlo + xhi) / 2.0, (ylo + yhi) / 2.0);
        let half = 0.55 * (xhi - xlo).max(yhi - ylo);
        let inner = Block::bordered().inner(map);
        let (xh, yh) = bounds(inner, half);
        let policy = data.map_or("", |d| d.placements_policy.as_str());
        let title = if map.width >= 60 {
            format!(" placements, top-down: x {xlo:.2}–{xhi:.2} m, y {ylo:.2}–{yhi:.2} m ")
        } else {
            " placements, top-down (x, y) ".to_string()
        };
        let any_failed_teacher = placements.iter().any(|p| p.teacher_success == Some(false));
        let legend = if any_failed_teacher && map.width >= 76 {
            format!(
                " ■ train (□ its teacher failed)  ● test  green success, red failure ({policy}) "
            )
        } else if map.width >= 56 {
            format!(" ■ train  ● test  green success, red failure ({policy}) ")
        } else {
            " ■ train ● test ".to_string()
        };
        frame.render_widget(
            Canvas::default()
                .block(Block::bordered().title(title).title_bottom(legend))
                .marker(Marker::Braille)
                .x_bounds([cx - xh, cx + xh])
                .y_bounds([cy - yh, cy + yh])
                .paint(move |ctx| {
                    if let Some([[x0, x1], [y0, y1]]) = rect {
                        for (a, b, c, d) in [
                            (x0, y0, x1, y0),
                            (x1, y0, x1, y1),
                            (x1, y1, x0, y1),
                            (x0, y1, x0, y0),
                        ] {
                            ctx.draw(&CLine::new(a, b, c, d, Color::DarkGray));
                        }
                    }
                    ctx.layer();
                    for p in placements {
                        let color = match p.success {
                            Some(true) => GOAL,
                            Some(false) => Color::Red,
                            None => Color::DarkGray,
                        };
                        let glyph = match p.split {
                            Split::Train if p.teacher_success == Some(false) => "□",
                            Split::Train => "■",
                            Split::Test => "●",
                        };
                        ctx.print(p.x, p.y, Span::styled(glyph, Style::new().fg(color)));
                    }
                }),
            map,
        );
    }

    let frac = |(s, n): (u64, u64)| {
        if n == 0 {
            "-".to_string()
        } else {
            format!("{s}/{n}  {:.2}", s as f64 / n as f64)
        }
    };
    let rows: Vec<Row> = match data {
        Some(d) if !d.results.is_empty() => d
            .results
            .iter()
            .map(|r| {
                Row::new(vec![
                    r.policy.clone(),
                    frac(r.train),
                    frac(r.test),
                    frac((r.train.0 + r.test.0, r.train.1 + r.test.1)),
                ])
            })
            .collect(),
        _ => vec![Row::new(vec!["-", "-", "-", "-"]).style(dim)],
    };
    frame.render_widget(
        Table::new(
            rows,
            [
                Constraint::Length(10),
                Constraint::Length(12),
                Constraint::Length(12),
                Constraint::Length(12),
            ],
        )
        .header(
            Row::new(["policy", "train", "test", "overall"])
                .style(Style::new().add_modifier(Modifier::BOLD)),
        )
        .block(Block::bordered().title(" successes and rate (Table III) ")),
        results,
    );
}

/// The task row of the Generalize screen's editor: a built-in task (a path is typed with
/// Enter). The workbench's: a change loads the task with `task NAME`.
pub const GEN_TASK: ParamInfo = ParamInfo {
    name: "task",
    unit: "-",
    kind: ParamKind::Choice {
        choices: crate::task::BUILTIN_TASKS,
        default: "u_shape",
    },
    doc: "the task the run is on: the workbench's (a change loads it with `task NAME`); Enter types a built-in name or the path of a task.toml",
};

/// The training placements row of the Generalize screen's editor (the range of the
/// command language's `generalize train=N`).
pub const GEN_TRAIN: ParamInfo = ParamInfo {
    name: "train",
    unit: "placements",
    kind: ParamKind::Integer {
        min: 1,
        max: 1000,
        default: 10,
    },
    doc: "training placements: an iLQG teacher on each, cloned into the network (the paper: 10)",
};

/// The test placements row of the Generalize screen's editor (`generalize test=N`).
pub const GEN_TEST: ParamInfo = ParamInfo {
    name: "test",
    unit: "placements",
    kind: ParamKind::Integer {
        min: 0,
        max: 1000,
        default: 20,
    },
    doc: "test placements: unseen in training, only the network runs there (the paper: 20)",
};

/// The policy row of the Generalize screen's editor (`generalize policy=P`).
pub const GEN_POLICY: ParamInfo = ParamInfo {
    name: "policy",
    unit: "-",
    kind: ParamKind::Choice {
        choices: &["attention", "mlp", "both"],
        default: "attention",
    },
    doc: "the network cloned and evaluated: the attention network, the MLP, or both (Table III's columns)",
};

fn workbench_row(name: &str) -> &'static ParamInfo {
    PARAMS.iter().find(|p| p.name == name).unwrap_or(&PARAMS[0])
}

/// The rows of the Generalize screen's editor, in order: the task, the run's own train, test
/// and policy, and the workbench's seed, max_iterations (iLQG iterations per placement),
/// pretrain (auxiliary placements), pretrain_goals (where their references end) and dagger
/// (data-aggregation rounds after cloning).
pub fn generalize_rows() -> [&'static ParamInfo; 9] {
    [
        &GEN_TASK,
        &GEN_TRAIN,
        &GEN_TEST,
        &GEN_POLICY,
        workbench_row("seed"),
        workbench_row("max_iterations"),
        workbench_row("pretrain"),
        workbench_row("pretrain_goals"),
        workbench_row("dagger"),
    ]
}

/// The value row `i` of the Generalize screen's editor shows.
pub fn generalize_value(ui: &UiState, i: usize) -> ParamValue {
    let rows = generalize_rows();
    let g = &ui.generalize.setup;
    match rows[i.min(rows.len() - 1)].name {
        "task" => ParamValue::Choice(g.task.clone()),
        "train" => ParamValue::Integer(g.train),
        "test" => ParamValue::Integer(g.test),
        "policy" => ParamValue::Choice(g.policy.clone()),
        name => ui.train.params.get(name).unwrap_or(ParamValue::Integer(0)),
    }
}

/// The `generalize` action the Generalize screen's editor describes.
pub fn generalize_action(ui: &UiState) -> Action {
    Action::generalize(
        ui.generalize.setup.train,
        ui.generalize.setup.test,
        ui.generalize.setup.policy.clone(),
    )
}

/// The Generalize screen: the run's editor and `g`.
pub(crate) fn generalize_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let rows = generalize_rows();
    let sel = ui.generalize.sel.min(rows.len() - 1);
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.generalize.sel = sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => ui.generalize.sel = (sel + 1).min(rows.len() - 1),
        KeyCode::Home => ui.generalize.sel = 0,
        KeyCode::End => ui.generalize.sel = rows.len() - 1,
        KeyCode::Left | KeyCode::Char('h') | KeyCode::Right | KeyCode::Char('l') => {
            let current = generalize_value(ui, sel);
            return step_row(ui, key, (rows[sel], current), set_generalize);
        }
        KeyCode::Enter => {
            let text = generalize_value(ui, sel).to_string();
            ui.prompt.set_text(&text);
            ui.mode = Mode::EditSetup;
        }
        KeyCode::Char('g') => return vec![UiCommand::Apply(generalize_action(ui))],
        _ => {}
    }
    Vec::new()
}

/// A new value for a row of the Generalize screen's editor: the run's own rows change the
/// editor (the action `g` issues carries them); the task and the workbench's parameters
/// issue `task NAME` or `set NAME VALUE`.
fn set_generalize(ui: &mut UiState, name: &str, value: ParamValue) -> Vec<UiCommand> {
    let g = &mut ui.generalize.setup;
    match (name, value) {
        ("task", ParamValue::Choice(task)) => {
            g.task = task.clone();
            vec![UiCommand::Apply(Action::LoadTask { task })]
        }
        ("train", ParamValue::Integer(n)) => {
            g.train = n;
            ui.info(format!("the run: {n} training placements (g starts it)"));
            Vec::new()
        }
        ("test", ParamValue::Integer(n)) => {
            g.test = n;
            ui.info(format!("the run: {n} test placements (g starts it)"));
            Vec::new()
        }
        ("policy", ParamValue::Choice(p)) => {
            ui.info(format!("the run: policy {p} (g starts it)"));
            ui.generalize.setup.policy = p;
            Vec::new()
        }
        (name, value) => set_param(ui, name, value),
    }
}

/// Typing a value for a row of the Generalize screen's editor: Enter checks its range and
/// applies it (a task is any name or path: the workbench checks it when it loads it).
pub(crate) fn setup_edit_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let parse = |ui: &UiState, text: &str| {
        let rows = generalize_rows();
        let sel = ui.generalize.sel.min(rows.len() - 1);
        let info = rows[sel];
        let v = if info.name != "task" {
            info.parse_value(text).map_err(|e| e.to_string())?
        } else if text.is_empty() {
            return Err(
                "task: type a built-in name (peg, gear, u_shape) or a task.toml path".to_string(),
            );
        } else {
            ParamValue::Choice(text.to_string())
        };
        Ok((info.name, v, Some(generalize_value(ui, sel))))
    };
    value_prompt_key(ui, key, parse, set_generalize)
}
