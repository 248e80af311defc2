//! The Plan screen: the reference in 3D and the time slider along it.

use super::*;

use crossterm::event::{KeyCode, KeyEvent};

use crate::tui::state::UiCommand;
use crate::workbench::Action;

/// The Plan screen's time slider.
#[derive(Debug, Clone, Default)]
pub struct PlanState {
    /// Mirrors the plan: its steps (0: no plan).
    pub len: usize,
    /// The step the slider is on (default 0, the start).
    pub cursor: usize,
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

/// The Plan screen: `p` plans, the time slider's keys, and the camera's.
pub(crate) fn plan_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Char('p') => return vec![UiCommand::Apply(Action::Plan)],
        KeyCode::Char('{') => ui.plan.cursor = ui.plan.cursor.saturating_sub(10),
        KeyCode::Char('}') => {
            ui.plan.cursor = (ui.plan.cursor + 10).min(ui.plan.len.saturating_sub(1))
        }
        KeyCode::Char('[') => ui.plan.cursor = ui.plan.cursor.saturating_sub(1),
        KeyCode::Char(']') => {
            ui.plan.cursor = (ui.plan.cursor + 1).min(ui.plan.len.saturating_sub(1))
        }
        _ => {
            ui.view3d.key(key);
        }
    }
    Vec::new()
}
