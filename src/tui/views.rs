//! The views: read-only functions of plain data. [`render`] draws the whole screen from a
//! [`ViewState`]; the screen views ([`render_task`], [`render_plan`], [`render_train`],
//! [`render_generalise`], [`render_sessions`]) take only the data they draw, so a later
//! stage is wired in by filling that data.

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
    GeneraliseData, GeneraliseSetup, PlanData, Split, TaskInfo, TrainData, profile_line,
};
use super::state::{HelpLine, Mode, Tab, UiState, generalise_rows};
use super::view3d::{Camera, Edge};
use crate::session::SessionSummary;
use crate::workbench::{Outcome, PARAMS, ParamInfo, ParamKind, Params, Progress, command};
use tui_input::Input;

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
    /// The parameters of a generalisation run.
    pub generalise_setup: GeneraliseSetup,
    /// A generalisation run's results, once the workbench has some.
    pub generalise: Option<&'a GeneraliseData>,
    /// The running `generalize` action and its latest progress.
    pub generalise_job: Option<(String, Option<Progress>)>,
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
                &v.ui.camera,
            ),
            None => render_no_task(frame, body, v),
        },
        Tab::Plan => match (v.plan, v.scene) {
            (Some(p), s) => render_plan(frame, body, s, p, &v.ui.camera, v.ui.plan_cursor),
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
                shown: &v.ui.params,
                committed: v.params,
                sel: v.ui.param_sel,
                editing: (v.ui.mode == Mode::EditParam).then_some(&v.ui.input),
            },
        ),
        Tab::Generalise => render_generalise(
            frame,
            body,
            &GeneraliseEditor {
                setup: &v.generalise_setup,
                sel: v.ui.gen_sel,
                editing: (v.ui.mode == Mode::EditSetup).then_some(&v.ui.input),
            },
            v.generalise,
            v.generalise_job.as_ref(),
        ),
        Tab::Sessions => match v.replay {
            Some(r) => render_replay(frame, body, r, v.ui.replay_pos),
            None => render_sessions(
                frame,
                body,
                v.sessions,
                v.ui.session_sel,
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
    match (&v.ui.message, v.last) {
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
                let info = &PARAMS[ui.param_sel.min(PARAMS.len() - 1)];
                edit_prefix = format!("set {} = ", info.name);
                edit_prefix.as_str()
            }
            Mode::EditSetup => {
                let rows = generalise_rows();
                let info = rows[ui.gen_sel.min(rows.len() - 1)];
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
        let scroll = ui.input.visual_scroll(width);
        let value: String = ui.input.value().chars().skip(scroll).collect();
        let mut spans = vec![
            Span::styled(prefix, Style::new().fg(ACCENT)),
            Span::raw(value),
        ];
        if ui.completions.len() > 1 {
            spans.push(Span::styled(
                format!(
                    "   ({}/{} completions)",
                    ui.completion_idx + 1,
                    ui.completions.len()
                ),
                Style::new().fg(Color::DarkGray),
            ));
        }
        frame.render_widget(Paragraph::new(Line::from(spans)), area);
        let x = area.x + plen + (ui.input.visual_cursor().saturating_sub(scroll)) as u16;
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
/// the language and the parameters, scrolled to `ui.overlay_scroll`.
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
    render_overlay(frame, area, lines, ui.overlay_scroll, title);
}

/// The message log overlay: every message of the session, errors in red, scrolled to
/// `ui.overlay_scroll`.
fn render_messages(frame: &mut Frame, area: Rect, ui: &UiState) {
    let mut lines: Vec<Line> = ui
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
    render_overlay(frame, area, lines, ui.overlay_scroll, " messages ".into());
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

fn render_no_task(frame: &mut Frame, area: Rect, v: &ViewState) {
    let text = if let Some(e) = v.scene_error {
        Span::styled(
            format!("the task's models could not be loaded: {e}"),
            Style::new().fg(Color::Red),
        )
    } else if v.scene_loading || v.header.job.is_some() {
        Span::raw("loading the task's models ...")
    } else {
        Span::raw("no task loaded: `:task peg` (or gear, u_shape, or a path to a task.toml)")
    };
    frame.render_widget(
        Paragraph::new(text)
            .wrap(Wrap { trim: true })
            .block(Block::bordered().title(" Task ")),
        area,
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

fn mm3(b: &[f64; 3]) -> String {
    format!("{:.2} x {:.2} x {:.2} mm", b[0], b[1], b[2])
}

/// The Task screen: the parts and their fit, the robot, the starts, the parameters, and
/// the wireframe of the fixed part and the grasped part at `start` and at the goal.
pub fn render_task(
    frame: &mut Frame,
    area: Rect,
    s: &TaskInfo,
    params: &Params,
    start: Option<&str>,
    camera: &Camera,
) {
    let left_w = (area.width * 11 / 20).clamp(36.min(area.width), 64);
    let [left, right] =
        Layout::horizontal([Constraint::Length(left_w), Constraint::Min(10)]).areas(area);
    let dim = Style::new().fg(Color::DarkGray);
    let head = Style::new().add_modifier(Modifier::BOLD);
    let mut lines = vec![
        Line::from(vec![
            Span::styled(s.name.clone(), head.fg(ACCENT)),
            Span::raw(format!(": {}", s.description)),
        ]),
        Line::styled(format!("{}  content {}", s.origin, s.content_hash), dim),
        Line::raw(format!(
            "clearance {} · success within {} mm",
            s.clearance_mm.map_or("-".into(), |c| format!("{c} mm")),
            s.success_mm
        )),
        Line::raw(format!(
            "T = {} + {} steps of {} s",
            s.t_traj, s.t_final, s.dt
        )),
        Line::raw(format!(
            "robot {}: {} -> {}, {} DoF",
            s.robot, s.chain.0, s.chain.1, s.dof
        )),
    ];
    for (p, color) in s.parts.iter().zip([FIXED, START]) {
        lines.push(Line::from(vec![
            Span::styled(format!("{} ", p.role), head.fg(color)),
            Span::styled(format!("`{}` ", p.name), head),
            Span::styled(p.file.clone(), dim),
        ]));
        lines.push(Line::raw(format!(
            "  {}, {} tris, {} piece{} ({})",
            mm3(&p.bbox_mm),
            p.triangles,
            p.pieces,
            if p.pieces == 1 { "" } else { "s" },
            p.collision
        )));
        for seg in &p.profile {
            lines.push(Line::raw(format!("  {}", profile_line(seg))));
        }
    }
    let mut sl = vec![Span::raw("starts ")];
    for (n, _, _) in &s.starts {
        if Some(n.as_str()) == start {
            sl.push(Span::styled(
                format!("▸{n} "),
                Style::new().fg(START).add_modifier(Modifier::BOLD),
            ));
        } else {
            sl.push(Span::raw(format!(" {n} ")));
        }
    }
    lines.push(Line::from(sl));
    if let Some(d) = start.and_then(|n| s.starts.iter().find(|x| x.0 == n)) {
        lines.push(Line::styled(format!("  {}", d.1), dim));
    }
    lines.push(Line::raw(format!(
        "kp {}  kd {}  samples {}  kl_step {}",
        params.kp, params.kd, params.samples, params.kl_step
    )));
    lines.push(Line::raw(format!(
        "t_traj {}  t_final {}  seed {}  method {}",
        params.t_traj,
        params.t_final,
        params.seed,
        params.method.name()
    )));
    let w = left.width.saturating_sub(1) as usize;
    let lines: Vec<Line> = lines.into_iter().map(|l| ellipsize_line(l, w)).collect();
    frame.render_widget(
        Paragraph::new(lines).block(Block::new().borders(Borders::RIGHT)),
        left,
    );
    let sp = start.and_then(|n| s.start_pose(n));
    let title = format!(
        " fixed · {} · goal ",
        match start {
            Some(n) => format!("start {n}"),
            None => "no start".into(),
        }
    );
    let mut keys = vec![("━", "fixed", FIXED), ("━", "goal", GOAL)];
    if sp.is_some() {
        keys.push(("━", "start", START));
    }
    let view = (right, title, legend(&keys));
    frame.render_widget(parts_canvas(s, sp, camera, view, &[], |_| {}), right);
}

/// The Plan view: the reference trajectory's three end-effector points over the parts
/// (plan points as dots, the T_final goal points marked `◆`, the slider's step `●`), and a
/// time slider.
pub fn render_plan(
    frame: &mut Frame,
    area: Rect,
    scene: Option<&TaskInfo>,
    plan: &PlanData,
    camera: &Camera,
    cursor: usize,
) {
    let [canvas_area, slider] =
        Layout::vertical([Constraint::Min(3), Constraint::Length(1)]).areas(area);
    let n = plan.ee.len();
    let cursor = cursor.min(n.saturating_sub(1));
    let t_traj = plan.t_traj.min(n);
    let path: Vec<(f64, f64)> = plan.ee[..t_traj]
        .iter()
        .flat_map(|tri| tri.iter().map(|p| camera.project(p)))
        .collect();
    let goal: Vec<(f64, f64)> = plan.ee[t_traj..]
        .iter()
        .flat_map(|tri| tri.iter().map(|p| camera.project(p)))
        .collect();
    let here: Vec<(f64, f64)> = plan
        .ee
        .get(cursor)
        .map(|tri| tri.iter().map(|p| camera.project(p)).collect())
        .unwrap_or_default();
    let fit: Vec<(f64, f64)> = path.iter().chain(&goal).copied().collect();
    let extra = move |ctx: &mut Context| {
        for k in 0..3 {
            for w in plan.ee[..t_traj].windows(2) {
                let (a, b) = (camera.project(&w[0][k]), camera.project(&w[1][k]));
                ctx.draw(&CLine::new(a.0, a.1, b.0, b.1, Color::Blue));
            }
        }
        ctx.draw(&Points::new(&path, ACCENT));
        ctx.layer();
        if let Some(&(x, y)) = goal.first() {
            ctx.print(x, y, Span::styled("◆", Style::new().fg(GOAL)));
        }
        for &(x, y) in goal.iter().skip(1).step_by(3).take(3) {
            ctx.print(x, y, Span::styled("◆", Style::new().fg(GOAL)));
        }
        for &(x, y) in &here {
            ctx.print(x, y, Span::styled("●", Style::new().fg(Color::Magenta)));
        }
    };
    let title = format!(
        " plan: {} steps along the plan, {} on the goal ",
        t_traj,
        n - t_traj
    );
    let keys = legend(&[
        ("━", "fixed", FIXED),
        ("━", "goal", GOAL),
        ("·", "plan", ACCENT),
        ("◆", "on the goal", GOAL),
        ("●", "this step", Color::Magenta),
    ]);
    match scene {
        Some(s) => frame.render_widget(
            parts_canvas(s, None, camera, (canvas_area, title, keys), &fit, extra),
            canvas_area,
        ),
        None => {
            let (cols, rows) = (
                canvas_area.width.saturating_sub(2),
                canvas_area.height.saturating_sub(2),
            );
            let (xb, yb) = camera.fit(fit.into_iter(), cols, rows);
            frame.render_widget(
                Canvas::default()
                    .block(Block::bordered().title(title).title_bottom(keys))
                    .marker(Marker::Braille)
                    .x_bounds(xb)
                    .y_bounds(yb)
                    .paint(extra),
                canvas_area,
            )
        }
    }
    frame.render_widget(
        Paragraph::new(time_slider(
            cursor,
            n,
            t_traj,
            plan.dt,
            slider.width as usize,
        )),
        slider,
    );
}

/// `t = 1.70 s  step 34/100  [━━━━━●─────]` with the plan/goal boundary marked `┃`.
pub fn time_slider(cursor: usize, n: usize, t_traj: usize, dt: f64, width: usize) -> String {
    let head = format!(
        "t = {:.2} s  step {}/{}  ",
        cursor as f64 * dt,
        cursor + 1,
        n
    );
    let w = width.saturating_sub(head.chars().count() + 2).max(4);
    let pos = |i: usize| if n <= 1 { 0 } else { i * (w - 1) / (n - 1) };
    let (c, b) = (pos(cursor), pos(t_traj.min(n.saturating_sub(1))));
    let track: String = (0..w)
        .map(|i| {
            if i == c {
                '●'
            } else if i == b && t_traj < n {
                '┃'
            } else if i < c {
                '━'
            } else {
                '─'
            }
        })
        .collect();
    format!("{head}[{track}]")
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
    let mut st = TableState::default().with_selected(Some(sel));
    frame.render_stateful_widget(
        Table::new(rows, widths)
            .column_spacing(1)
            .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
            .row_highlight_style(Style::new().add_modifier(Modifier::REVERSED))
            .highlight_symbol("▸")
            .block(
                Block::bordered().title(
                    if PARAMS
                        .iter()
                        .any(|p| ed.shown.get(p.name).ok() != ed.committed.get(p.name).ok())
                    {
                        " parameters (* queued behind the job: :queue) "
                    } else {
                        " parameters (Enter edits, ←→ steps) "
                    },
                ),
            ),
        top,
        &mut st,
    );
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
    let narrow = area.width < 70;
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
    // A summary longer than the width wraps onto a second line rather than losing its end.
    let line = Line::from(spans);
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
        .y_axis(
            Axis::default()
                .bounds([clo, chi])
                .labels(axis_labels(clo, chi, |x| format!("{x:.2}"))),
        ),
        cost_area,
    );

    // The cost of every step of the latest iteration: the samples' mean (what the iteration
    // optimised) and the new controller's noise-free rollout.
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
        58.. => vec![
            Span::raw(" cost per step, latest iteration: "),
            Span::styled("samples", Style::new().fg(Color::Blue)),
            Span::raw(" "),
            Span::styled("noise-free", Style::new().fg(START)),
            Span::raw(" "),
        ],
        37.. => vec![
            Span::raw(" cost per step: "),
            Span::styled("samples", Style::new().fg(Color::Blue)),
            Span::raw(" "),
            Span::styled("noise-free", Style::new().fg(START)),
            Span::raw(" "),
        ],
        _ => vec![Span::raw(" cost/step ")],
    };
    frame.render_widget(
        Chart::new(vec![
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(Color::Blue))
                .data(&samples_cost),
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(START))
                .data(&eval_cost),
        ])
        .block(
            Block::bordered()
                .title(Line::from(step_title))
                .title_bottom(Line::from(" t (s) ").right_aligned()),
        )
        .x_axis(
            Axis::default()
                .bounds([0.0, tmax_c])
                .labels(axis_labels(0.0, tmax_c, |x| format!("{x:.1}"))),
        )
        .y_axis(
            Axis::default()
                .bounds([slo, shi])
                .labels(axis_labels(slo, shi, |x| format!("{x:.2}"))),
        ),
        step_area,
    );

    // Distances on a log scale: the 2 mm line sits where the eye can tell 1.9 from 2.1 mm
    // while the samples start tens of millimetres away.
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
        .map(|s| {
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(Color::Blue))
                .data(s)
        })
        .collect();
    sets.push(
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(GOAL))
            .data(&line),
    );
    sets.push(
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(START))
            .data(&eval),
    );
    frame.render_widget(
        Chart::new(sets)
            .block(
                Block::bordered()
                    .title(Line::from(vec![
                        Span::raw(if dist_area.width >= 48 {
                            " to goal (mm, log): "
                        } else {
                            " to goal: "
                        }),
                        Span::styled("samples", Style::new().fg(Color::Blue)),
                        Span::raw(" "),
                        Span::styled("noise-free", Style::new().fg(START)),
                        Span::raw(" "),
                        Span::styled(format!("{} mm", t.success_mm), Style::new().fg(GOAL)),
                        Span::raw(" "),
                    ]))
                    .title_bottom(Line::from(" t (s) ").right_aligned()),
            )
            .x_axis(
                Axis::default()
                    .bounds([0.0, tmax])
                    .labels(axis_labels(0.0, tmax, |x| format!("{x:.1}"))),
            )
            .y_axis(
                Axis::default()
                    .bounds([ylo as f64, yhi as f64])
                    .labels(decade_labels(ylo, yhi)),
            ),
        dist_area,
    );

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
    let (widths, header): (Vec<Constraint>, Vec<&str>) = if wide {
        (
            vec![
                Constraint::Length(4),
                Constraint::Length(10),
                Constraint::Length(8),
                Constraint::Length(9),
                Constraint::Length(5),
                Constraint::Length(9),
                Constraint::Length(10),
                Constraint::Length(8),
                Constraint::Length(7),
            ],
            vec![
                "iter",
                "cost",
                "kl",
                "eta",
                "step",
                "final mm",
                "samples mm",
                "rollouts",
                "success",
            ],
        )
    } else {
        (
            vec![
                Constraint::Length(4),
                Constraint::Length(8),
                Constraint::Length(5),
                Constraint::Length(8),
                Constraint::Length(4),
            ],
            vec!["iter", "cost", "kl", "final mm", "ok"],
        )
    };
    frame.render_widget(
        Table::new(rows, widths)
            .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
            .block(Block::bordered().title(" iterations ")),
        table,
    );
}

/// The Generalise screen's editor as the view draws it.
pub struct GeneraliseEditor<'a> {
    /// The run's parameters (train, test, policy; the workbench's task, seed, iterations).
    pub setup: &'a GeneraliseSetup,
    /// The selected row (an index into [`generalise_rows`]).
    pub sel: usize,
    /// The value being typed for the selected row, if one is.
    pub editing: Option<&'a Input>,
}

/// The phases of a generalisation run in order, as its progress names them.
/// (`gps` runs only with `set gps_rounds N`, N > 0; `dagger` unless `set dagger 0`.)
pub const GENERALISE_PHASES: [&str; 7] = [
    "placements",
    "ilqg",
    "pretrain",
    "cloning",
    "gps",
    "dagger",
    "evaluation",
];

/// The Generalise screen: on the left the run's editor and, while it runs, a gauge of the
/// current phase and the phases done; on the right a top-down map of the placements coloured
/// by split and outcome, and the results table like the paper's Table III. `job` is the
/// running `generalize` action and its latest progress.
pub fn render_generalise(
    frame: &mut Frame,
    area: Rect,
    ed: &GeneraliseEditor,
    data: Option<&GeneraliseData>,
    job: Option<&(String, Option<Progress>)>,
) {
    let left_w = (area.width * 2 / 5).clamp(30.min(area.width), 48);
    let [left, right] =
        Layout::horizontal([Constraint::Length(left_w), Constraint::Min(0)]).areas(area);
    let rows = generalise_rows();
    let table_h = (rows.len() as u16 + 3).min(left.height);
    let [editor, rest] =
        Layout::vertical([Constraint::Length(table_h), Constraint::Min(0)]).areas(left);
    render_generalise_editor(frame, editor, ed);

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
    render_generalise_run(frame, run_area, ed.setup, data, job);
    render_generalise_results(frame, right, data);
}

/// The rows of the run's editor: name, value (the typed text while editing), unit and range.
fn render_generalise_editor(frame: &mut Frame, area: Rect, ed: &GeneraliseEditor) {
    let rows = generalise_rows();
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
    let mut st = TableState::default().with_selected(Some(sel));
    frame.render_stateful_widget(
        Table::new(table_rows, widths)
            .column_spacing(1)
            .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
            .row_highlight_style(Style::new().add_modifier(Modifier::REVERSED))
            .highlight_symbol("▸")
            .block(Block::bordered().title(if area.width >= 40 {
                " generalisation run (Enter edits, ←→ steps) "
            } else {
                " generalisation run "
            })),
        area,
        &mut st,
    );
}

/// The run's state: while it runs, the current phase's gauge and the phases done; else the
/// command `g` issues and the latest run's teachers.
fn render_generalise_run(
    frame: &mut Frame,
    area: Rect,
    setup: &GeneraliseSetup,
    data: Option<&GeneraliseData>,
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
                .and_then(|p| GENERALISE_PHASES.iter().position(|x| *x == p.phase));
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
            let mut more: Vec<Line> = Vec::with_capacity(GENERALISE_PHASES.len());
            let mut i = 0;
            while i < GENERALISE_PHASES.len() {
                let ph = GENERALISE_PHASES[i];
                let mut spans = mark(i, ph);
                if ph == "gps" && GENERALISE_PHASES.get(i + 1) == Some(&"dagger") {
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
                    let run = if d.cancelled {
                        "latest run, cancelled after its first teachers (no network trained)"
                    } else {
                        "latest run"
                    };
                    lines.push(Line::raw(format!(
                        "{run}: {}/{} teachers inserted (iLQG on the training placements){noisy}; {} unreachable draws redrawn",
                        d.teacher.0, d.teacher.1, d.rejected
                    )));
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

/// The map of the placements and Table III (the Generalise screen's right side; an opened
/// session draws a recorded run with it too).
pub fn render_generalise_results(frame: &mut Frame, area: Rect, data: Option<&GeneraliseData>) {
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

fn short_time(rfc: &str) -> String {
    rfc.get(..19).unwrap_or(rfc).replace('T', " ")
}

/// The Sessions screen: the stored sessions, the selected one highlighted.
pub fn render_sessions(
    frame: &mut Frame,
    area: Rect,
    sessions: &[SessionSummary],
    sel: usize,
    live: Option<&SessionSummary>,
) {
    let rows = sessions.iter().map(|s| {
        // The session being recorded has no end record yet: it is live, not interrupted,
        // and its task and actions are the workbench's now.
        let (s, state, color) = match live.filter(|l| l.id == s.id) {
            Some(l) => (l, "live (this)", ACCENT),
            None if s.interrupted => (s, "interrupted", START),
            None => (s, "finished", GOAL),
        };
        Row::new(vec![
            Cell::from(short_time(&s.started)),
            Cell::from(s.task.clone().unwrap_or_else(|| "-".into())),
            Cell::from(format!("{:>7}", s.actions)),
            Cell::from(state).style(Style::new().fg(color)),
            Cell::from(s.id.clone()),
        ])
    });
    let title = format!(
        " {} stored session{} ",
        sessions.len(),
        if sessions.len() == 1 { "" } else { "s" }
    );
    let table = Table::new(
        rows,
        [
            Constraint::Length(19),
            Constraint::Length(10),
            Constraint::Length(7),
            Constraint::Length(11),
            Constraint::Min(20),
        ],
    )
    .header(
        Row::new(["started (UTC)", "task", "actions", "state", "id"])
            .style(Style::new().add_modifier(Modifier::BOLD)),
    )
    .row_highlight_style(Style::new().add_modifier(Modifier::REVERSED))
    .highlight_symbol("▸")
    .block(Block::bordered().title(title));
    let mut st =
        TableState::default().with_selected(if sessions.is_empty() { None } else { Some(sel) });
    if sessions.is_empty() {
        frame.render_widget(
            Paragraph::new("no stored sessions yet").block(Block::bordered().title(" sessions ")),
            area,
        );
    } else {
        frame.render_stateful_widget(table, area, &mut st);
    }
}

/// An opened session: its actions, the selected one highlighted, and its recorded outcome.
pub fn render_replay(frame: &mut Frame, area: Rect, r: &ReplayView, pos: usize) {
    let list_w = (area.width * 2 / 5).clamp(20.min(area.width), 48);
    let [left, right] =
        Layout::horizontal([Constraint::Length(list_w), Constraint::Min(10)]).areas(area);
    let rows = r.steps.iter().enumerate().map(|(i, (c, res))| {
        let mark = match res {
            Ok(o) if o.is_failed_assertion() => Span::styled("✗", Style::new().fg(Color::Red)),
            Ok(_) => Span::styled("✓", Style::new().fg(GOAL)),
            Err(_) => Span::styled("!", Style::new().fg(Color::Red)),
        };
        Row::new(vec![
            Cell::from(format!("{i:>3}")),
            Cell::from(mark),
            Cell::from(c.clone()),
        ])
    });
    let title = format!(
        " {} · {} · {} ",
        r.id,
        r.task.as_deref().unwrap_or("-"),
        if r.interrupted {
            "interrupted"
        } else {
            "finished"
        }
    );
    let mut st = TableState::default().with_selected(Some(pos));
    frame.render_stateful_widget(
        Table::new(
            rows,
            [
                Constraint::Length(3),
                Constraint::Length(1),
                Constraint::Min(10),
            ],
        )
        .row_highlight_style(Style::new().add_modifier(Modifier::REVERSED))
        .block(Block::bordered().title(title)),
        left,
        &mut st,
    );
    let plot = r.plots.get(pos).and_then(Option::as_ref);
    let mut lines = vec![Line::styled(
        format!("opened by `{}` at {}", r.front, short_time(&r.started)),
        Style::new().fg(Color::DarkGray),
    )];
    if let Some((c, res)) = r.steps.get(pos) {
        lines.push(Line::styled(
            format!("{pos}: {c}"),
            Style::new().add_modifier(Modifier::BOLD),
        ));
        match res {
            Ok(o) => {
                lines.push(Line::raw(o.summary()));
                lines.push(Line::styled(
                    format!(
                        "kind {}{}",
                        o.kind(),
                        if plot.is_some() {
                            " · plotted from the record, nothing recomputed"
                        } else {
                            ""
                        }
                    ),
                    Style::new().fg(Color::DarkGray),
                ));
                if plot.is_none() {
                    lines.extend(outcome_fields(o));
                }
            }
            Err(e) => lines.push(Line::styled(
                format!("error: {e}"),
                Style::new().fg(Color::Red),
            )),
        }
    }
    let block =
        Block::bordered().title(format!(" recorded outcome {}/{} ", pos + 1, r.steps.len()));
    match plot {
        None => frame.render_widget(
            Paragraph::new(lines)
                .wrap(Wrap { trim: false })
                .block(block),
            right,
        ),
        Some(plot) => {
            let inner = block.inner(right);
            frame.render_widget(block, right);
            let head_h = (lines.len() as u16 + 1).min(inner.height / 3).max(1);
            let [head, body] =
                Layout::vertical([Constraint::Length(head_h), Constraint::Min(0)]).areas(inner);
            frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), head);
            match plot {
                ReplayPlot::Train(t) => render_training(frame, body, t),
                ReplayPlot::Generalise(g) => render_generalise_results(frame, body, Some(g)),
                ReplayPlot::Plan(p) => {
                    let cam = Camera::looking_at(nalgebra::Point3::origin());
                    render_plan(frame, body, None, p, &cam, p.t_traj.saturating_sub(1))
                }
            }
        }
    }
}

/// The outcome's numbers by path, a long list of numbers (a curve) as one line: its length,
/// first and last values.
fn outcome_fields(o: &Outcome) -> Vec<Line<'static>> {
    let fields = o.scalar_fields();
    let mut out = Vec::new();
    let mut i = 0;
    while i < fields.len() {
        let (k, v) = &fields[i];
        // `distance_mm[0]`, `distance_mm[1]`, ...: a run of one array's elements.
        if let Some(base) = k.strip_suffix("[0]") {
            let n = fields[i..]
                .iter()
                .take_while(|(k2, _)| {
                    k2.strip_prefix(base)
                        .and_then(|r| r.strip_prefix('['))
                        .and_then(|r| r.strip_suffix(']'))
                        .is_some_and(|d| d.bytes().all(|b| b.is_ascii_digit()))
                })
                .count();
            if n > 6 {
                out.push(Line::raw(format!(
                    "  {base} = [{v}, ..., {}] ({n} values)",
                    fields[i + n - 1].1
                )));
                i += n;
                continue;
            }
        }
        out.push(Line::raw(format!("  {k} = {v}")));
        i += 1;
    }
    out
}

/// Project helper for tests and benches: where a world point lands in view coordinates.
pub fn project(camera: &Camera, p: &Point3<f64>) -> (f64, f64) {
    camera.project(p)
}
