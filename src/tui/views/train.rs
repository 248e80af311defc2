//! The Train screen: the parameter editor and the training's iterations and curves.

use super::*;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use crate::tui::state::{UiCommand, value_prompt_key};
use crate::workbench::{Action, ParamValue};

/// The Train screen's parameter editor: the values it shows and its selected row.
#[derive(Debug, Clone, Default)]
pub struct TrainState {
    /// The parameters as the editor shows them: the workbench's, with the `set`s that are
    /// queued or running applied (the application keeps it up to date; a key that issues a
    /// `set` applies it here at once, so repeated steps add up).
    pub params: Params,
    /// The selected row (an index into [`PARAMS`]; default 0, the first).
    pub sel: usize,
}

/// The parameter editor as the Train screen draws it.
pub struct ParamEditor<'a> {
    /// The values shown: the workbench's with the queued `set`s applied.
    pub shown: &'a Params,
    /// The workbench's values (a shown value that differs is marked as waiting).
    pub committed: &'a Params,
    /// The selected row (index into [`PARAMS`]).
    pub sel: usize,
    /// The value being typed for the selected row, if one is.
    pub editing: Option<&'a Input>,
}

/// A parameter's range in a few characters: `0–10000`, `1–2000`, `≥ 0`, `5 choices`.
pub fn compact_range(p: &ParamInfo) -> String {
    fn num(x: f64) -> String {
        if x != 0.0 && x.abs() < 1e-3 {
            format!("{x:e}")
        } else {
            format!("{x}")
        }
    }
    match p.kind {
        ParamKind::Real { min, max, .. } => format!("{}–{}", num(min), num(max)),
        ParamKind::Integer { min, max, .. } if max == u64::MAX => format!("≥ {min}"),
        ParamKind::Integer { min, max, .. } => format!("{min}–{max}"),
        ParamKind::Choice { choices, .. } => format!("{} choices", choices.len()),
    }
}

/// The parameter table (name, value, unit, range when there is room) and, under it, the
/// selected parameter's range, default and meaning.
pub fn render_params(frame: &mut Frame, area: Rect, ed: &ParamEditor) {
    let table_h = (PARAMS.len() as u16 + 3).min(area.height);
    let [top, detail] =
        Layout::vertical([Constraint::Length(table_h), Constraint::Min(0)]).areas(area);
    let wide = area.width >= 56;
    let sel = ed.sel.min(PARAMS.len() - 1);
    let rows = PARAMS.iter().enumerate().map(|(i, p)| {
        let shown = ed
            .shown
            .get(p.name)
            .map(|v| v.to_string())
            .unwrap_or_default();
        let pending = ed.shown.get(p.name).ok() != ed.committed.get(p.name).ok();
        let value = match ed.editing {
            Some(input) if i == sel => Cell::from(format!("{}▏", input.value()))
                .style(Style::new().fg(Color::Black).bg(START)),
            _ if pending => Cell::from(format!("{shown}*")).style(Style::new().fg(START)),
            _ => Cell::from(shown),
        };
        let mut cells = vec![Cell::from(p.name), value, Cell::from(p.unit)];
        if wide {
            cells.push(Cell::from(compact_range(p)).style(Style::new().fg(Color::DarkGray)));
        }
        Row::new(cells)
    });
    let mut widths = vec![
        Constraint::Length(14),
        Constraint::Length(if wide { 12 } else { 9 }),
        Constraint::Length(10),
    ];
    let mut header = vec!["parameter", "value", "unit"];
    if wide {
        widths.push(Constraint::Min(8));
        header.push("range");
    }
    let title = if PARAMS
        .iter()
        .any(|p| ed.shown.get(p.name).ok() != ed.committed.get(p.name).ok())
    {
        " parameters (* queued behind the job: :queue) "
    } else {
        " parameters (Enter edits, ←→ steps) "
    };
    render_editor(frame, top, Table::new(rows, widths), (header, sel), title);
    let p = &PARAMS[sel];
    let mut lines = vec![Line::from(vec![
        Span::styled(p.name, Style::new().fg(ACCENT).add_modifier(Modifier::BOLD)),
        Span::raw(format!(
            " in {} {}, default {}",
            p.range(),
            p.unit,
            p.default_value()
        )),
    ])];
    lines.push(Line::styled(p.doc, Style::new().fg(Color::DarkGray)));
    if PARAMS
        .iter()
        .any(|q| ed.shown.get(q.name).ok() != ed.committed.get(q.name).ok())
    {
        lines.push(Line::styled(
            "* waiting: the `set` runs after the job before it",
            Style::new().fg(START),
        ));
    }
    let detail_h = (lines.len() as u16 + 3).min(detail.height);
    let [detail, rest] =
        Layout::vertical([Constraint::Length(detail_h), Constraint::Min(0)]).areas(detail);
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), detail);
    // With room to spare, the keys of the screen.
    if rest.height >= 9 {
        let keys: Vec<Line> = [
            ("r", "train to success or max_iterations"),
            ("n", "one more iteration"),
            ("e", "noise-free rollout"),
            ("x, Esc", "cancel the running job"),
            ("↑↓ / ←→", "select / step a parameter"),
            ("Enter", "type a value"),
        ]
        .iter()
        .map(|(k, d)| {
            Line::from(vec![
                Span::styled(format!("{k:<9}"), Style::new().fg(ACCENT)),
                Span::raw(*d),
            ])
        })
        .collect();
        frame.render_widget(
            Paragraph::new(keys).block(Block::bordered().title(" keys ")),
            Rect { height: 8, ..rest },
        );
    }
}

/// The Train screen: the parameter editor on the left; on the right the training (or what
/// to press for one).
pub fn render_train(frame: &mut Frame, area: Rect, t: Option<&TrainData>, ed: &ParamEditor) {
    let left_w = if area.width >= 120 {
        62
    } else {
        (area.width * 9 / 20).clamp(38.min(area.width), 44)
    };
    let [left, right] =
        Layout::horizontal([Constraint::Length(left_w), Constraint::Min(0)]).areas(area);
    render_params(frame, left, ed);
    match t {
        Some(t) => render_training(frame, right, t),
        None => frame.render_widget(
            Paragraph::new(vec![
                Line::raw("no training yet."),
                Line::raw(""),
                Line::raw("r  train from scratch to success or max_iterations (plans first)"),
                Line::raw("n  one iLQG iteration on the current plan (ilqg 1)"),
                Line::raw("e  the noise-free rollout of the first controller"),
            ])
            .wrap(Wrap { trim: true })
            .block(Block::bordered().title(" training ")),
            right,
        ),
    }
}

/// `x` with `decimals` decimals, or in scientific notation when that does not fit `width`.
fn fixed(x: f64, decimals: usize, width: usize) -> String {
    let s = format!("{x:.decimals$}");
    if s.chars().count() <= width {
        s
    } else {
        format!("{x:.1e}")
    }
}

/// Decade labels `0.1`, `1`, `10` for a log10 axis from `lo` to `hi` (whole decades).
fn decade_labels(lo: i32, hi: i32) -> Vec<Line<'static>> {
    (lo..=hi)
        .map(|e| {
            let v = 10f64.powi(e);
            Line::raw(if e < 0 {
                format!("{:.*}", (-e) as usize, v)
            } else {
                format!("{v:.0}")
            })
        })
        .collect()
}

/// The training: a summary line, the cost per iteration, the cost per time step of the latest
/// iteration (the samples' mean and the noise-free rollout), the distance to the goal over
/// time of the samples and of the noise-free rollout with the success line (log scale), and
/// the iterations table.
pub fn render_training(frame: &mut Frame, area: Rect, t: &TrainData) {
    let table_h = (t.rows.len() as u16 + 3).min(area.height / 3).max(4);
    let line = training_summary(t, area.width < 70);
    // A summary longer than the width wraps onto a second line rather than losing its end.
    let [summary, charts, table] = Layout::vertical([
        Constraint::Length(if line.width() > area.width as usize {
            2
        } else {
            1
        }),
        Constraint::Min(4),
        Constraint::Length(table_h),
    ])
    .areas(area);
    frame.render_widget(Paragraph::new(line).wrap(Wrap { trim: true }), summary);

    // Wide: the two cost charts stacked beside the distances; narrow: side by side above them.
    let wide_charts = charts.width >= 90;
    let [costs, dist_area] = if wide_charts {
        Layout::horizontal([Constraint::Percentage(45), Constraint::Percentage(55)]).areas(charts)
    } else {
        Layout::vertical([Constraint::Percentage(45), Constraint::Percentage(55)]).areas(charts)
    };
    let [cost_area, step_area] = if wide_charts {
        Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(costs)
    } else {
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(costs)
    };

    render_iteration_costs(frame, cost_area, t);
    render_step_costs(frame, step_area, t);
    render_distances(frame, dist_area, t);
    render_iterations(frame, table, t);
}

/// The Train screen's summary line: method, iterations, rollouts, the noise-free distance, the
/// executions again and the polishing (`narrow`: abbreviated).
fn training_summary(t: &TrainData, narrow: bool) -> Line<'static> {
    let last = t.rows.last();
    let mut spans = vec![Span::styled(
        t.method.clone(),
        Style::new().fg(ACCENT).add_modifier(Modifier::BOLD),
    )];
    let (n, r) = (t.rows.len(), last.map_or(0, |r| r.rollouts));
    spans.push(Span::raw(if narrow {
        format!(" · {n} it")
    } else {
        format!(
            " · {n} iteration{} · {r} rollouts",
            if n == 1 { "" } else { "s" }
        )
    }));
    if let Some(d) = t.distance_mm.last() {
        let d = last.map_or(*d, |r| r.final_distance_mm);
        let ok = last.map_or(d <= t.success_mm, |r| r.success);
        spans.push(Span::raw(if narrow {
            format!(" · {d:.2} mm ")
        } else {
            format!(" · noise-free {d:.2} mm ")
        }));
        spans.push(Span::styled(
            if ok { "success" } else { "not yet" },
            Style::new().fg(if ok { GOAL } else { Color::Red }),
        ));
    }
    if let Some((ok, n)) = t.repeats {
        spans.push(Span::raw(if narrow {
            format!(" · again {ok}/{n}")
        } else {
            format!(" · executed again {ok}/{n}")
        }));
    }
    if let Some(p) = &t.polish {
        spans.push(Span::raw(if narrow {
            format!(" · rehearsed {}/{}", p.rehearsal_successes, p.rehearsals)
        } else {
            format!(
                " · kept iteration {}, rehearsed {}/{}",
                p.kept_iterations, p.rehearsal_successes, p.rehearsals
            )
        }));
    }
    if t.live {
        spans.push(Span::styled(" · running", Style::new().fg(START)));
    }
    Line::from(spans)
}

/// The cost of every iteration so far.
fn render_iteration_costs(frame: &mut Frame, cost_area: Rect, t: &TrainData) {
    let cost: Vec<(f64, f64)> = t
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| (i as f64 + 1.0, r.cost))
        .collect();
    let (clo, chi) = range(cost.iter().map(|p| p.1));
    let n = cost.len().max(2) as f64;
    frame.render_widget(
        Chart::new(vec![
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(if cost.len() > 1 {
                    GraphType::Line
                } else {
                    GraphType::Scatter
                })
                .style(Style::new().fg(ACCENT))
                .data(&cost),
        ])
        .block(
            Block::bordered()
                .title(if cost_area.width >= 30 {
                    " cost per iteration "
                } else {
                    " cost/iter "
                })
                .title_bottom(Line::from(" iteration ").right_aligned()),
        )
        .x_axis(
            Axis::default()
                .bounds([1.0, n])
                .labels(count_labels(1.0, n)),
        )
        .y_axis(value_axis(clo, chi, |x| format!("{x:.2}"))),
        cost_area,
    );
}

/// The cost of every step of the latest iteration: the samples' mean (what the iteration
/// optimised) and the new controller's noise-free rollout.
fn render_step_costs(frame: &mut Frame, step_area: Rect, t: &TrainData) {
    let per_step = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .map(|(i, c)| (i as f64 * t.dt, *c))
            .collect()
    };
    let samples_cost = per_step(&t.cost_per_step);
    let eval_cost = per_step(&t.eval_cost_per_step);
    let (slo, shi) = range(samples_cost.iter().chain(&eval_cost).map(|p| p.1));
    let steps_c = t.cost_per_step.len().max(t.eval_cost_per_step.len());
    let tmax_c = (steps_c.max(2) - 1) as f64 * t.dt;
    let step_title = match step_area.width {
        58.. => series_title(" cost per step, latest iteration: "),
        37.. => series_title(" cost per step: "),
        _ => vec![Span::raw(" cost/step ")],
    };
    frame.render_widget(
        Chart::new(vec![
            line_series(&samples_cost, Color::Blue),
            line_series(&eval_cost, START),
        ])
        .block(
            Block::bordered()
                .title(Line::from(step_title))
                .title_bottom(Line::from(" t (s) ").right_aligned()),
        )
        .x_axis(value_axis(0.0, tmax_c, |x| format!("{x:.1}")))
        .y_axis(value_axis(slo, shi, |x| format!("{x:.2}"))),
        step_area,
    );
}

/// The distances to the goal over time with the success distance, on a log scale: the 2 mm
/// line sits where the eye can tell 1.9 from 2.1 mm while the samples start tens of
/// millimetres away.
fn render_distances(frame: &mut Frame, dist_area: Rect, t: &TrainData) {
    const FLOOR_MM: f64 = 1e-3;
    let lg = |d: f64| d.max(FLOOR_MM).log10();
    let series = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .map(|(i, d)| (i as f64 * t.dt, lg(*d)))
            .collect()
    };
    let samples: Vec<Vec<(f64, f64)>> = t.samples_mm.iter().map(|s| series(s)).collect();
    let eval = series(&t.distance_mm);
    let steps = t
        .samples_mm
        .iter()
        .map(Vec::len)
        .chain([t.distance_mm.len()])
        .max()
        .unwrap_or(0);
    let tmax = (steps.max(2) - 1) as f64 * t.dt;
    let (ylo, yhi) = range(
        samples
            .iter()
            .flatten()
            .chain(&eval)
            .map(|p| p.1)
            .chain([lg(t.success_mm)]),
    );
    let ylo = (ylo.floor() as i32).min(lg(t.success_mm).floor() as i32);
    let yhi = (yhi.ceil() as i32).max(ylo + 1);
    let line = [(0.0, lg(t.success_mm)), (tmax, lg(t.success_mm))];
    let mut sets: Vec<Dataset> = samples
        .iter()
        .map(|s| line_series(s, Color::Blue))
        .collect();
    sets.push(line_series(&line, GOAL));
    sets.push(line_series(&eval, START));
    let mut title = series_title(if dist_area.width >= 48 {
        " to goal (mm, log): "
    } else {
        " to goal: "
    });
    title.extend([
        Span::styled(format!("{} mm", t.success_mm), Style::new().fg(GOAL)),
        Span::raw(" "),
    ]);
    frame.render_widget(
        Chart::new(sets)
            .block(
                Block::bordered()
                    .title(Line::from(title))
                    .title_bottom(Line::from(" t (s) ").right_aligned()),
            )
            .x_axis(value_axis(0.0, tmax, |x| format!("{x:.1}")))
            .y_axis(
                Axis::default()
                    .bounds([ylo as f64, yhi as f64])
                    .labels(decade_labels(ylo, yhi)),
            ),
        dist_area,
    );
}

/// The table of iterations, the latest at the bottom.
fn render_iterations(frame: &mut Frame, table: Rect, t: &TrainData) {
    let wide = table.width >= 70;
    let visible = table.height.saturating_sub(3) as usize;
    let skip = t.rows.len().saturating_sub(visible);
    let rows = t.rows.iter().enumerate().skip(skip).map(|(i, r)| {
        let ok = Cell::from(if r.success { "yes" } else { "no" })
            .style(Style::new().fg(if r.success { GOAL } else { Color::Red }));
        if wide {
            Row::new(vec![
                Cell::from(format!("{}", i + 1)),
                Cell::from(fixed(r.cost, 4, 10)),
                Cell::from(fixed(r.kl, 3, 8)),
                Cell::from(fixed(r.eta, 3, 9)),
                Cell::from(fixed(r.step_mult, 2, 5)),
                Cell::from(format!("{:.2}", r.final_distance_mm)),
                Cell::from(format!("{:.2}", r.samples_final_mm)),
                Cell::from(format!("{}", r.rollouts)),
                ok,
            ])
        } else {
            Row::new(vec![
                Cell::from(format!("{}", i + 1)),
                Cell::from(fixed(r.cost, 3, 8)),
                Cell::from(fixed(r.kl, 2, 5)),
                Cell::from(format!("{:.2}", r.final_distance_mm)),
                ok,
            ])
        }
    });
    // Each column's width and header.
    let columns: &[(u16, &str)] = if wide {
        &[
            (4, "iter"),
            (10, "cost"),
            (8, "kl"),
            (9, "eta"),
            (5, "step"),
            (9, "final mm"),
            (10, "samples mm"),
            (8, "rollouts"),
            (7, "success"),
        ]
    } else {
        &[
            (4, "iter"),
            (8, "cost"),
            (5, "kl"),
            (8, "final mm"),
            (4, "ok"),
        ]
    };
    let (widths, header): (Vec<Constraint>, Vec<&str>) = columns
        .iter()
        .map(|&(w, h)| (Constraint::Length(w), h))
        .unzip();
    frame.render_widget(
        Table::new(rows, widths)
            .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
            .block(Block::bordered().title(" iterations ")),
        table,
    );
}

/// A line series of `data` in `color`, drawn in Braille dots.
fn line_series(data: &[(f64, f64)], color: Color) -> Dataset<'_> {
    Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::new().fg(color))
        .data(data)
}

/// An axis over `[lo, hi]` labelled at both ends and the middle, each label formatted by `fmt`.
fn value_axis(lo: f64, hi: f64, fmt: impl Fn(f64) -> String) -> Axis<'static> {
    Axis::default()
        .bounds([lo, hi])
        .labels(axis_labels(lo, hi, fmt))
}

/// A chart title: `lead`, then the legend of the samples (blue) and the noise-free rollout.
fn series_title(lead: &'static str) -> Vec<Span<'static>> {
    vec![
        Span::raw(lead),
        Span::styled("samples", Style::new().fg(Color::Blue)),
        Span::raw(" "),
        Span::styled("noise-free", Style::new().fg(START)),
        Span::raw(" "),
    ]
}

/// The Train screen: the parameter editor and the training keys.
pub(crate) fn train_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.train.sel = ui.train.sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => {
            ui.train.sel = (ui.train.sel + 1).min(PARAMS.len() - 1)
        }
        KeyCode::Home => ui.train.sel = 0,
        KeyCode::End => ui.train.sel = PARAMS.len() - 1,
        KeyCode::Left | KeyCode::Char('h') | KeyCode::Right | KeyCode::Char('l') => {
            let info = &PARAMS[ui.train.sel.min(PARAMS.len() - 1)];
            let Ok(current) = ui.train.params.get(info.name) else {
                return Vec::new();
            };
            return step_row(ui, key, (info, current), set_param);
        }
        KeyCode::Enter => {
            let info = &PARAMS[ui.train.sel.min(PARAMS.len() - 1)];
            let text = ui
                .train
                .params
                .get(info.name)
                .map(|v| v.to_string())
                .unwrap_or_default();
            ui.prompt.set_text(&text);
            ui.mode = Mode::EditParam;
        }
        KeyCode::Char('r') => {
            return vec![UiCommand::Apply(Action::train(None, None))];
        }
        KeyCode::Char('n') => return vec![UiCommand::Apply(Action::ilqg(1))],
        KeyCode::Char('e') => return vec![UiCommand::Apply(Action::Eval)],
        _ => {}
    }
    Vec::new()
}

/// Typing a parameter value: Enter checks it as the workbench does and issues the `set`.
pub(crate) fn edit_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let parse = |ui: &UiState, text: &str| {
        let info = &PARAMS[ui.train.sel.min(PARAMS.len() - 1)];
        // The workbench's own message (name, value, range, unit) on a bad value.
        let v = info.parse_value(text).map_err(|e| e.to_string())?;
        Ok((info.name, v, ui.train.params.get(info.name).ok()))
    };
    value_prompt_key(ui, key, parse, set_param)
}

/// Left or Right (h, l) on an editor row holding `current`: one step of its value (ten with
/// Shift) `apply`d, or a message when it is at that end of its range already.
pub(crate) fn step_row(
    ui: &mut UiState,
    key: KeyEvent,
    (info, current): (&ParamInfo, ParamValue),
    apply: fn(&mut UiState, &str, ParamValue) -> Vec<UiCommand>,
) -> Vec<UiCommand> {
    let up = matches!(key.code, KeyCode::Right | KeyCode::Char('l'));
    let shift = key.modifiers.contains(KeyModifiers::SHIFT);
    let next = step_value(&info.kind, &current, up, if shift { 10 } else { 1 });
    if next == current {
        ui.info(format!(
            "{} is at the {} of {}",
            info.name,
            if up { "top" } else { "bottom" },
            info.range()
        ));
        return Vec::new();
    }
    apply(ui, info.name, next)
}

/// Issue `set NAME VALUE` and show the value at once (the application confirms or reverts
/// it when the workbench has run the action).
pub(crate) fn set_param(ui: &mut UiState, name: &str, value: ParamValue) -> Vec<UiCommand> {
    // A value out of range is not shown (the workbench says why, and records the error).
    let _ = ui.train.params.set(name, &value);
    vec![UiCommand::Apply(Action::SetParam {
        name: name.to_string(),
        value,
    })]
}

/// One step of a parameter's value, `times` steps at once, kept in its range. Whole numbers
/// step by 1; real numbers by half of their decade (50 -> 55, 0.2 -> 0.25, 1e-5 -> 1.5e-5),
/// rounded to that step so repeated steps land on round values; a choice cycles.
pub fn step_value(kind: &ParamKind, v: &ParamValue, up: bool, times: u32) -> ParamValue {
    match (kind, v) {
        (ParamKind::Integer { min, max, .. }, ParamValue::Integer(i)) => {
            let t = times as u64;
            ParamValue::Integer(if up {
                i.saturating_add(t).min(*max)
            } else {
                i.saturating_sub(t).max(*min)
            })
        }
        (ParamKind::Real { min, max, .. }, ParamValue::Real(x)) => {
            let mut x = *x;
            for _ in 0..times {
                x = real_step(x, *min, *max, up);
            }
            ParamValue::Real(x)
        }
        (ParamKind::Real { .. }, ParamValue::Integer(i)) => {
            step_value(kind, &ParamValue::Real(*i as f64), up, times)
        }
        (ParamKind::Choice { choices, .. }, ParamValue::Choice(c)) => {
            let n = choices.len();
            let i = choices.iter().position(|x| x == c).unwrap_or(0);
            let j = if up {
                (i + times as usize) % n
            } else {
                (i + n * times as usize - times as usize) % n
            };
            ParamValue::Choice(choices[j].to_string())
        }
        _ => v.clone(),
    }
}

fn real_step(x: f64, min: f64, max: f64, up: bool) -> f64 {
    // The step is half the decade of the value (of the value just below it going down, so
    // 10 steps down to 9.5, not to 5); from 0 it is a hundredth of the range's top decade.
    let probe = if up { x } else { x * (1.0 - 1e-9) };
    let step = if probe.abs() > 0.0 && probe.is_finite() {
        10f64.powf(probe.abs().log10().floor()) / 2.0
    } else {
        10f64.powf((max.abs().max(min.abs()) / 100.0).log10().floor())
    };
    let next = if up { x + step } else { x - step };
    let digits = (-(step.log10().floor()) as i32 + 1).clamp(0, 15) as usize;
    let rounded = format!("{:.*}", digits, (next / step).round() * step)
        .parse::<f64>()
        .unwrap_or(next);
    if rounded < min {
        // Going below the range: its bottom, unless that is where the value is (then 0 is
        // not a step for a range that starts above it).
        min
    } else {
        rounded.min(max)
    }
}
