//! The Task screen: what the task is, measured on its CAD, and its parts in 3D.

use super::*;

use crossterm::event::{KeyCode, KeyEvent};

use crate::tui::state::UiCommand;
use crate::workbench::Action;

pub(super) fn render_no_task(frame: &mut Frame, area: Rect, v: &ViewState) {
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

/// The Task screen: `s` the next start, and the camera's keys.
pub(crate) fn task_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Char('s') => {
            if ui.starts.is_empty() {
                ui.error("no task loaded: `:task NAME` first");
                return Vec::new();
            }
            let next = match ui
                .start
                .as_ref()
                .and_then(|s| ui.starts.iter().position(|x| x == s))
            {
                Some(i) => (i + 1) % ui.starts.len(),
                None => 0,
            };
            return vec![UiCommand::Apply(Action::SetStart {
                start: ui.starts[next].clone(),
            })];
        }
        _ => {
            ui.view3d.key(key);
        }
    }
    Vec::new()
}
