//! The screens, one module each: the screen's own state (such as [`TrainState`]), its keys,
//! and its view ([`render_task`], [`render_plan`], [`render_train`], [`render_generalize`],
//! [`render_sessions`]). The views are read-only functions of plain data: [`render`] draws the
//! whole screen from a [`ViewState`], and each screen view takes only the data it draws, so a
//! later stage is wired in by filling that data. This module holds the frame around them
//! (header, tabs, messages, status line, overlays) and what they share.

use nalgebra::{Isometry3, Point3};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Context, Line as CLine, Points};
use ratatui::widgets::{
    Axis, Block, Borders, Cell, Chart, Clear, Dataset, Gauge, GraphType, Paragraph, Row, Table,
    TableState, Tabs, Wrap,
};

use super::app::{ReplayPlot, ReplayView};
use super::data::{
    GeneralizeData, GeneralizeSetup, PlanData, Split, TaskInfo, TrainData, profile_line,
};
use super::state::{HelpLine, Mode, Tab, UiState};
use super::view3d::{Camera, Edge};
use crate::session::SessionSummary;
use crate::workbench::{Outcome, PARAMS, ParamInfo, ParamKind, Params, Progress, command};
use tui_input::Input;

mod generalize;
mod plan;
mod sessions;
mod task;
mod train;

pub use generalize::*;
pub use plan::*;
pub use sessions::*;
pub use task::*;
pub use train::*;

/// What the header shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    /// `peg (48242987)`: the name and the head of the content hash.
    pub task: Option<String>,
    /// The chosen start.
    pub start: Option<String>,
    /// The session being recorded (or the one replayed).
    pub session: Option<String>,
    /// The running job and its latest progress.
    pub job: Option<(String, Option<Progress>)>,
    /// How long the running job and its latest phase have run (s; wall clock, shown only).
    pub elapsed_s: Option<(f64, f64)>,
    /// Actions waiting behind it.
    pub queued: usize,
}

/// Everything the screen shows, borrowed.
pub struct ViewState<'a> {
    /// The UI's own state.
    pub ui: &'a UiState,
    /// The header line.
    pub header: Header,
    /// The workbench's parameters.
    pub params: &'a Params,
    /// The loaded task's scene, once loaded.
    pub scene: Option<&'a TaskInfo>,
    /// Models are being loaded.
    pub scene_loading: bool,
    /// Why the models could not be loaded.
    pub scene_error: Option<&'a str>,
    /// The plan, once the workbench has one.
    pub plan: Option<&'a PlanData>,
    /// What changed since the plan was made, when it no longer matches ([`State::plan_stale`]).
    ///
    /// [`State::plan_stale`]: crate::workbench::State::plan_stale
    pub plan_stale: Option<String>,
    /// Policy-search progress, once the workbench has some.
    pub train: Option<&'a TrainData>,
    /// Stored sessions, oldest first.
    pub sessions: &'a [SessionSummary],
    /// The opened stored session.
    pub replay: Option<&'a ReplayView>,
    /// The session being recorded, as its listing row would read now.
    pub live_session: Option<SessionSummary>,
    /// The latest outcome's summary.
    pub last: Option<&'a str>,
    /// The parameters of a generalization run.
    pub generalize_setup: GeneralizeSetup,
    /// A generalization run's results, once the workbench has some.
    pub generalize: Option<&'a GeneralizeData>,
    /// The running `generalize` action and its latest progress.
    pub generalize_job: Option<(String, Option<Progress>)>,
}

const FIXED: Color = Color::Gray;

const START: Color = Color::Yellow;

const GOAL: Color = Color::Green;

const ACCENT: Color = Color::Cyan;

/// The warning over the Plan and Train screens that the plan no longer matches its inputs,
/// wrapped to at most two lines; returns the area left below it.
fn render_stale(frame: &mut Frame, area: Rect, why: &str) -> Rect {
    let text = format!(
        "⚠ the plan is stale ({why} since it was made): p on the Plan screen plans again (r plans first)"
    );
    let mut lines = wrap_words(&text, area.width.max(1) as usize);
    lines.truncate(2);
    let h = lines.len() as u16;
    let [warn, rest] = Layout::vertical([Constraint::Length(h), Constraint::Min(0)]).areas(area);
    let style = Style::new().fg(Color::Yellow);
    let lines: Vec<Line> = lines.into_iter().map(|l| Line::styled(l, style)).collect();
    frame.render_widget(Paragraph::new(lines), warn);
    rest
}

/// The smallest terminal the screens are laid out for (columns, rows); below it the screen
/// says so instead of drawing cut boxes.
pub const MIN_SIZE: (u16, u16) = (80, 24);

/// The screen of a terminal smaller than [`MIN_SIZE`]: its size, the size needed, and that
/// `q` still quits (the session goes on being recorded).
fn render_too_small(frame: &mut Frame, area: Rect) {
    let text = format!(
        "terminal too small: {}x{}; fitbench needs {}x{}. Enlarge the window (q quits; the session is kept)",
        area.width, area.height, MIN_SIZE.0, MIN_SIZE.1
    );
    frame.render_widget(
        Paragraph::new(text)
            .style(Style::new().fg(Color::Yellow))
            .wrap(Wrap { trim: true }),
        area,
    );
}

/// Draw the whole screen.
pub fn render(frame: &mut Frame, area: Rect, v: &ViewState) {
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        render_too_small(frame, area);
        return;
    }
    let message = message_text(v);
    let msg_h = message_rows(message.0, area.width);
    let [head, tabs, full_body, msg, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Min(3),
        Constraint::Length(msg_h),
        Constraint::Length(1),
    ])
    .areas(area);
    render_header(frame, head, &v.header);
    render_tabs(frame, tabs, v.ui.tab);
    let body = match (&v.plan_stale, v.ui.tab) {
        (Some(why), Tab::Plan | Tab::Train) => render_stale(frame, full_body, why),
        _ => full_body,
    };
    match v.ui.tab {
        Tab::Task => match v.scene {
            Some(s) => render_task(
                frame,
                body,
                s,
                v.params,
                v.ui.start.as_deref(),
                &v.ui.view3d.camera,
            ),
            None => render_no_task(frame, body, v),
        },
        Tab::Plan => match (v.plan, v.scene) {
            (Some(p), s) => render_plan(frame, body, s, p, &v.ui.view3d.camera, v.ui.plan.cursor),
            (None, _) => render_missing(
                frame,
                body,
                "Plan",
                "plan",
                "p",
                "the geometric motion planner (disassembly search over the CAD, reversed into a reference trajectory)",
            ),
        },
        Tab::Train => render_train(
            frame,
            body,
            v.train,
            &ParamEditor {
                shown: &v.ui.train.params,
                committed: v.params,
                sel: v.ui.train.sel,
                editing: (v.ui.mode == Mode::EditParam).then_some(&v.ui.prompt.input),
            },
        ),
        Tab::Generalize => render_generalize(
            frame,
            body,
            &GeneralizeEditor {
                setup: &v.generalize_setup,
                sel: v.ui.generalize.sel,
                editing: (v.ui.mode == Mode::EditSetup).then_some(&v.ui.prompt.input),
            },
            v.generalize,
            v.generalize_job.as_ref(),
        ),
        Tab::Sessions => match v.replay {
            Some(r) => render_replay(frame, body, r, v.ui.sessions.replay_pos),
            None => render_sessions(
                frame,
                body,
                v.sessions,
                v.ui.sessions.sel,
                v.live_session.as_ref(),
            ),
        },
    }
    render_message(frame, msg, message);
    render_status(frame, status, v.ui);
    if v.ui.mode == Mode::Messages {
        render_messages(frame, full_body, v.ui);
    }
    if v.ui.mode == Mode::Help {
        render_help(frame, full_body, v.ui);
    }
}

/// An editor's `table` of rows to choose from in a block titled `title`: a bold `header`, one
/// space between columns, the selected row `sel` reversed behind `▸`.
fn render_editor(
    frame: &mut Frame,
    area: Rect,
    table: Table<'_>,
    (header, sel): (Vec<&str>, usize),
    title: &str,
) {
    let mut st = TableState::default().with_selected(Some(sel));
    frame.render_stateful_widget(
        table
            .column_spacing(1)
            .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
            .row_highlight_style(Style::new().add_modifier(Modifier::REVERSED))
            .highlight_symbol("▸")
            .block(Block::bordered().title(title)),
        area,
        &mut st,
    );
}

fn bar(done: u64, total: u64, width: usize) -> String {
    let f = if total == 0 {
        0.0
    } else {
        (done as f64 / total as f64).clamp(0.0, 1.0)
    };
    let n = (f * width as f64).round() as usize;
    format!("{}{}", "█".repeat(n), "░".repeat(width - n))
}

/// `12 s` a job has run, and `~30 s left` in its phase once it has done part of it, at the
/// phase's rate so far (`phase_s` since it began; an estimate: a phase's units need not take
/// the same time).
pub fn elapsed_and_left(elapsed_s: f64, phase_s: f64, p: Option<&Progress>) -> String {
    let mut s = short_duration(elapsed_s);
    if let Some(p) = p
        && p.done > 0
        && p.total > p.done
    {
        let left = phase_s * (p.total - p.done) as f64 / p.done as f64;
        s += &format!(", ~{} left in {}", short_duration(left), p.phase);
    }
    s
}

/// `42 s`, `3 min 05 s`, `1 h 02 min`.
fn short_duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

fn render_header(frame: &mut Frame, area: Rect, h: &Header) {
    let sep = Span::styled(" │ ", Style::new().fg(Color::DarkGray));
    let mut spans = Vec::new();
    if area.width >= 100 {
        spans.push(Span::styled(
            "fitbench",
            Style::new().fg(ACCENT).add_modifier(Modifier::BOLD),
        ));
        spans.push(sep.clone());
    }
    spans.push(Span::raw(match &h.task {
        Some(t) => format!("task {t}"),
        None => "no task".into(),
    }));
    spans.push(sep.clone());
    spans.push(Span::raw(format!(
        "start {}",
        h.start.as_deref().unwrap_or("-")
    )));
    spans.push(sep.clone());
    match &h.job {
        Some((a, p)) => {
            let mut s = format!("▶ {a}");
            if let Some(p) = p {
                s += &format!(
                    " {} {}/{} {}",
                    p.phase,
                    p.done,
                    p.total,
                    bar(p.done, p.total, 8)
                );
            }
            if let Some((t, phase)) = h.elapsed_s {
                s += &format!(" {}", elapsed_and_left(t, phase, p.as_ref()));
            }
            if h.queued > 0 {
                s += &format!(" (+{} queued: :queue)", h.queued);
            }
            spans.push(Span::styled(s, Style::new().fg(START)));
        }
        None => spans.push(Span::styled("idle", Style::new().fg(Color::DarkGray))),
    }
    spans.push(sep);
    spans.push(Span::raw(format!(
        "session {}",
        h.session.as_deref().unwrap_or("-")
    )));
    let line = ellipsize_line(Line::from(spans), area.width as usize);
    frame.render_widget(Paragraph::new(line), area);
}

fn render_tabs(frame: &mut Frame, area: Rect, tab: Tab) {
    let titles = Tab::ALL
        .iter()
        .enumerate()
        .map(|(i, t)| format!("{} {}", i + 1, t.title()));
    frame.render_widget(
        Tabs::new(titles)
            .select(tab.index())
            .highlight_style(
                Style::new()
                    .fg(ACCENT)
                    .add_modifier(Modifier::BOLD | Modifier::REVERSED),
            )
            .divider("│"),
        area,
    );
}

/// Rows the message bar takes at most; a longer message ends in a pointer to the log.
pub const MESSAGE_ROWS: u16 = 3;

/// The message bar's text and style: the latest message, else the latest outcome's summary.
fn message_text<'a>(v: &'a ViewState) -> (&'a str, Style) {
    match (&v.ui.messages.current, v.last) {
        (Some(m), _) if m.error => (m.text.as_str(), Style::new().fg(Color::Red)),
        (Some(m), _) => (m.text.as_str(), Style::new()),
        (None, Some(l)) => (l, Style::new().fg(Color::DarkGray)),
        (None, None) => ("", Style::new()),
    }
}

/// The rows `text` wraps to at `width` columns, from 1 to [`MESSAGE_ROWS`].
fn message_rows(text: &str, width: u16) -> u16 {
    wrap_words(text, width.max(1) as usize)
        .len()
        .clamp(1, MESSAGE_ROWS as usize) as u16
}

/// `text` broken at spaces into lines of at most `width` columns (a word longer than a line
/// is broken inside).
pub fn wrap_words(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let mut word = word.to_string();
        loop {
            let (lw, ww) = (line.chars().count(), word.chars().count());
            let sep = usize::from(lw > 0);
            if lw + sep + ww <= width {
                if sep == 1 {
                    line.push(' ');
                }
                line += &word;
                break;
            }
            if lw > 0 {
                lines.push(std::mem::take(&mut line));
                continue;
            }
            let head: String = word.chars().take(width).collect();
            word = word.chars().skip(width).collect();
            lines.push(head);
        }
    }
    if !line.is_empty() || lines.is_empty() {
        lines.push(line);
    }
    lines
}

/// The message bar: the message wrapped; when it needs more rows than it has, the last row
/// ends in `… m: all of it`.
fn render_message(frame: &mut Frame, area: Rect, (text, style): (&str, Style)) {
    let w = area.width.max(1) as usize;
    let mut lines = wrap_words(text, w);
    let rows = area.height.max(1) as usize;
    if lines.len() > rows {
        lines.truncate(rows);
        let tail = " … m: all of it";
        let last = lines.last_mut().expect("rows >= 1");
        let keep = w.saturating_sub(tail.chars().count());
        *last = last.chars().take(keep).collect::<String>() + tail;
    }
    let lines: Vec<Line> = lines.into_iter().map(|l| Line::styled(l, style)).collect();
    frame.render_widget(Paragraph::new(lines), area);
}

fn render_status(frame: &mut Frame, area: Rect, ui: &UiState) {
    if matches!(ui.mode, Mode::Command | Mode::EditParam | Mode::EditSetup) {
        let edit_prefix;
        let prefix = match ui.mode {
            Mode::EditParam => {
                let info = &PARAMS[ui.train.sel.min(PARAMS.len() - 1)];
                edit_prefix = format!("set {} = ", info.name);
                edit_prefix.as_str()
            }
            Mode::EditSetup => {
                let rows = generalize_rows();
                let info = rows[ui.generalize.sel.min(rows.len() - 1)];
                edit_prefix = match info.name {
                    "task" => "task ".to_string(),
                    "train" | "test" | "policy" => format!("generalize {}=", info.name),
                    n => format!("set {n} = "),
                };
                edit_prefix.as_str()
            }
            _ => ":",
        };
        let plen = prefix.chars().count() as u16;
        let width = area.width.saturating_sub(plen) as usize;
        let scroll = ui.prompt.input.visual_scroll(width);
        let value: String = ui.prompt.input.value().chars().skip(scroll).collect();
        let mut spans = vec![
            Span::styled(prefix, Style::new().fg(ACCENT)),
            Span::raw(value),
        ];
        if ui.prompt.completions.len() > 1 {
            spans.push(Span::styled(
                format!(
                    "   ({}/{} completions)",
                    ui.prompt.completion_idx + 1,
                    ui.prompt.completions.len()
                ),
                Style::new().fg(Color::DarkGray),
            ));
        }
        frame.render_widget(Paragraph::new(Line::from(spans)), area);
        let x = area.x + plen + (ui.prompt.input.visual_cursor().saturating_sub(scroll)) as u16;
        frame.set_cursor_position((x.min(area.right().saturating_sub(1)), area.y));
    } else {
        frame.render_widget(
            Paragraph::new(Span::styled(
                keys_that_fit(ui.status_keys(), area.width as usize),
                Style::new().fg(Color::DarkGray),
            )),
            area,
        );
    }
}

/// The status line's keys (groups two spaces apart) in `width` columns: the last two groups
/// (help and quit) always, as many of the others as fit in their order, and the rest dropped
/// (the `?` help lists them all).
pub fn keys_that_fit(keys: &str, width: usize) -> String {
    let groups: Vec<&str> = keys.split("  ").collect();
    if keys.chars().count() <= width || groups.len() <= 2 {
        return ellipsize(keys, width);
    }
    let (rest, last) = groups.split_at(groups.len() - 2);
    let tail = last.join("  ");
    let mut kept: Vec<&str> = Vec::new();
    for g in rest {
        let len: usize = kept.iter().chain([g]).map(|k| k.chars().count() + 2).sum();
        if len + tail.chars().count() > width {
            break;
        }
        kept.push(g);
    }
    kept.push(&tail);
    ellipsize(&kept.join("  "), width)
}

/// `text` in `width` columns: itself when it fits, else cut to end in `…`.
pub fn ellipsize(text: &str, width: usize) -> String {
    if text.chars().count() <= width {
        return text.to_string();
    }
    let mut out: String = text.chars().take(width.saturating_sub(1)).collect();
    out.push('…');
    out
}

/// `line` in `width` columns: as it is when it fits, else its spans cut to end in `…`.
fn ellipsize_line(line: Line<'_>, width: usize) -> Line<'_> {
    if line.width() <= width {
        return line;
    }
    let mut left = width.saturating_sub(1);
    let mut spans = Vec::new();
    for sp in line.spans {
        if left == 0 {
            break;
        }
        let text: String = sp.content.chars().take(left).collect();
        left -= text.chars().count();
        spans.push(Span::styled(text, sp.style));
    }
    spans.push(Span::raw("…"));
    Line::from(spans).style(line.style)
}

/// The `?` overlay: the keys of the screen shown, the keys of every screen, the commands of
/// the language and the parameters, scrolled to `ui.messages.overlay_scroll`.
fn render_help(frame: &mut Frame, area: Rect, ui: &UiState) {
    let bold = Style::new().add_modifier(Modifier::BOLD);
    let lines: Vec<Line> = ui
        .help_lines()
        .into_iter()
        .map(|l| match l {
            HelpLine::Heading(h) => Line::styled(h, bold),
            HelpLine::Entry(k, d) => Line::from(vec![
                Span::styled(format!("{k:<16} "), Style::new().fg(ACCENT)),
                Span::raw(d),
            ]),
        })
        .collect();
    let title = format!(" help: {} screen ", ui.tab.title());
    render_overlay(frame, area, lines, ui.messages.overlay_scroll, title);
}

/// The message log overlay: every message of the session, errors in red, scrolled to
/// `ui.messages.overlay_scroll`.
fn render_messages(frame: &mut Frame, area: Rect, ui: &UiState) {
    let mut lines: Vec<Line> = ui
        .messages
        .log
        .iter()
        .map(|m| {
            let style = if m.error {
                Style::new().fg(Color::Red)
            } else {
                Style::new()
            };
            Line::styled(m.text.clone(), style)
        })
        .collect();
    if lines.is_empty() {
        lines.push(Line::raw("no messages yet"));
    }
    render_overlay(
        frame,
        area,
        lines,
        ui.messages.overlay_scroll,
        " messages ".into(),
    );
}

/// A bordered overlay of `lines`, wrapped, from line `first` on; its title says which lines
/// show and how to scroll and close it.
fn render_overlay(frame: &mut Frame, area: Rect, lines: Vec<Line>, first: usize, title: String) {
    let w = area.width.min(100);
    let r = Rect::new(area.x + (area.width - w) / 2, area.y, w, area.height);
    let inner_w = w.saturating_sub(2).max(1) as usize;
    let inner_h = area.height.saturating_sub(2) as usize;
    let n = lines.len();
    let first = first.min(n.saturating_sub(1));
    // The wrapped rows of the lines before `first`, which the paragraph scrolls past, and the
    // last line that fits below it.
    let rows = |l: &Line| l.width().div_ceil(inner_w).max(1);
    let skip: usize = lines[..first].iter().map(rows).sum();
    let mut shown = first;
    let mut used = 0;
    while shown < n && used + rows(&lines[shown]) <= inner_h.max(1) {
        used += rows(&lines[shown]);
        shown += 1;
    }
    let title = format!(
        "{title}lines {}-{} of {n} (↑↓ PgUp PgDn scroll, Esc closes) ",
        first + 1,
        shown.max(first + 1)
    );
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .scroll((skip.min(u16::MAX as usize) as u16, 0))
            .block(Block::bordered().title(title)),
        r,
    );
}

fn render_missing(frame: &mut Frame, area: Rect, title: &str, cmd: &str, key: &str, what: &str) {
    let built = command::COMMANDS.iter().any(|c| c.name == cmd);
    let text = if built {
        format!("no {cmd} yet: press {key} or type :{cmd}")
    } else {
        format!("not built in this version: {what}. The workbench has no `{cmd}` action yet.")
    };
    frame.render_widget(
        Paragraph::new(text)
            .wrap(Wrap { trim: true })
            .block(Block::bordered().title(format!(" {title} "))),
        area,
    );
}

/// View bounds for a canvas of `area` (Braille dots are about square): (x half, y half).
fn bounds(area: Rect, half: f64) -> (f64, f64) {
    let (w, h) = (area.width.max(1) as f64, area.height.max(1) as f64);
    let r = w / (2.0 * h);
    if r >= 1.0 {
        (half * r, half)
    } else {
        (half, half / r)
    }
}

fn draw_edges(
    ctx: &mut Context,
    edges: &[Edge],
    pose: &Isometry3<f64>,
    cam: &Camera,
    color: Color,
) {
    for [a, b] in edges {
        let (x1, y1) = cam.project(&(pose * a));
        let (x2, y2) = cam.project(&(pose * b));
        ctx.draw(&CLine::new(x1, y1, x2, y2, color));
    }
}

/// The wireframe canvas: the fixed part, the grasped part at `start` and at the goal.
/// The Task and Plan screens' 3D view: the fixed part, the grasped part at the goal and at
/// `start`, and `extra` drawn over them, fitted with the points `more` (already projected) to
/// the box and centred on the camera's target, with a legend of colours and markers below.
fn parts_canvas<'a>(
    s: &'a TaskInfo,
    start: Option<&'a Isometry3<f64>>,
    cam: &'a Camera,
    (area, title, legend): (Rect, String, Line<'a>),
    more: &[(f64, f64)],
    extra: impl Fn(&mut Context) + 'a,
) -> Canvas<'a, impl Fn(&mut Context) + 'a> {
    let (cols, rows) = (area.width.saturating_sub(2), area.height.saturating_sub(2));
    let (xb, yb) = cam.fit(
        s.view_points(start, cam).chain(more.iter().copied()),
        cols,
        rows,
    );
    Canvas::default()
        .block(Block::bordered().title(title).title_bottom(legend))
        .marker(Marker::Braille)
        .x_bounds(xb)
        .y_bounds(yb)
        .paint(move |ctx| {
            draw_edges(ctx, &s.fixed_edges, &s.fixed_pose, cam, FIXED);
            draw_edges(ctx, &s.grasped_edges, &s.goal_pose, cam, GOAL);
            if let Some(p) = start {
                draw_edges(ctx, &s.grasped_edges, p, cam, START);
            }
            ctx.layer();
            extra(ctx);
        })
}

/// A legend of `(marker, what, colour)` entries for a 3D view's bottom border.
fn legend(entries: &[(&str, &str, Color)]) -> Line<'static> {
    let mut spans = vec![Span::raw(" ")];
    for (mark, what, color) in entries {
        spans.push(Span::styled(mark.to_string(), Style::new().fg(*color)));
        spans.push(Span::raw(format!(" {what} ")));
    }
    Line::from(spans)
}

fn axis_labels(lo: f64, hi: f64, fmt: impl Fn(f64) -> String) -> Vec<Line<'static>> {
    vec![
        Line::raw(fmt(lo)),
        Line::raw(fmt((lo + hi) / 2.0)),
        Line::raw(fmt(hi)),
    ]
}

/// Labels of an axis of whole numbers (iterations): both ends, and the middle when it lies
/// between two of them.
fn count_labels(lo: f64, hi: f64) -> Vec<Line<'static>> {
    if hi - lo < 2.0 {
        return vec![Line::raw(format!("{lo:.0}")), Line::raw(format!("{hi:.0}"))];
    }
    axis_labels(lo, hi, |x| format!("{x:.0}"))
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

/// Project helper for tests and benches: where a world point lands in view coordinates.
pub fn project(camera: &Camera, p: &Point3<f64>) -> (f64, f64) {
    camera.project(p)
}
