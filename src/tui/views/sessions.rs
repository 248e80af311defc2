//! The Sessions screen: the stored sessions and one opened for stepping through.

use super::*;

use crossterm::event::{KeyCode, KeyEvent};

use crate::tui::state::UiCommand;

/// The Sessions screen: the listing's selected row and the opened session's position.
#[derive(Debug, Clone, Default)]
pub struct SessionsState {
    /// Mirrors the listing: how many stored sessions there are.
    pub count: usize,
    /// The selected row of the listing (default 0, the oldest).
    pub sel: usize,
    /// Mirrors the application: records of the opened session (0: none opened).
    pub replay_len: usize,
    /// The record of the opened session shown (default 0, the first).
    pub replay_pos: usize,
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
                ReplayPlot::Generalize(g) => render_generalize_results(frame, body, Some(g)),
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

/// The Sessions screen: the listing's selection, opening, verifying and refreshing it, and
/// stepping through an opened session.
pub(crate) fn sessions_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    if ui.sessions.replay_len > 0 {
        match key.code {
            KeyCode::Left | KeyCode::Char('h') | KeyCode::Up | KeyCode::Char('k') => {
                ui.sessions.replay_pos = ui.sessions.replay_pos.saturating_sub(1)
            }
            KeyCode::Right | KeyCode::Char('l') | KeyCode::Down | KeyCode::Char('j') => {
                ui.sessions.replay_pos =
                    (ui.sessions.replay_pos + 1).min(ui.sessions.replay_len - 1)
            }
            KeyCode::Home => ui.sessions.replay_pos = 0,
            KeyCode::End => ui.sessions.replay_pos = ui.sessions.replay_len - 1,
            KeyCode::Esc | KeyCode::Backspace => {
                ui.sessions.replay_len = 0;
                ui.sessions.replay_pos = 0;
            }
            KeyCode::Char('v') if ui.sessions.count > 0 => {
                return vec![UiCommand::VerifySession(ui.sessions.sel)];
            }
            _ => {}
        }
        return Vec::new();
    }
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.sessions.sel = ui.sessions.sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => {
            ui.sessions.sel = (ui.sessions.sel + 1).min(ui.sessions.count.saturating_sub(1))
        }
        KeyCode::Home => ui.sessions.sel = 0,
        KeyCode::End => ui.sessions.sel = ui.sessions.count.saturating_sub(1),
        KeyCode::Enter if ui.sessions.count > 0 => {
            return vec![UiCommand::OpenSession(ui.sessions.sel)];
        }
        KeyCode::Char('v') if ui.sessions.count > 0 => {
            return vec![UiCommand::VerifySession(ui.sessions.sel)];
        }
        KeyCode::Char('r') => return vec![UiCommand::RefreshSessions],
        _ => {}
    }
    Vec::new()
}
