//! The TUI's own state (tab, mode, prompt, camera, selections) and the pure key handler:
//! [`on_key`] turns a key into [`UiCommand`]s without touching a terminal or the workbench,
//! so every key sequence can be tested.

use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use nalgebra::Point3;
use tui_input::Input;
use tui_input::backend::crossterm::EventHandler;

use super::view3d::Camera;
use crate::workbench::{Action, command};

/// The screens, in tab order (number keys 1 to 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// The task: parts, fit, robot, wireframe.
    Task,
    /// The geometric plan.
    Plan,
    /// Policy search (iLQG).
    Train,
    /// Generalisation to new placements.
    Generalise,
    /// Stored sessions and replay.
    Sessions,
}

impl Tab {
    /// Every tab in order.
    pub const ALL: [Tab; 5] = [
        Tab::Task,
        Tab::Plan,
        Tab::Train,
        Tab::Generalise,
        Tab::Sessions,
    ];

    /// The tab's title.
    pub fn title(self) -> &'static str {
        match self {
            Tab::Task => "Task",
            Tab::Plan => "Plan",
            Tab::Train => "Train",
            Tab::Generalise => "Generalise",
            Tab::Sessions => "Sessions",
        }
    }

    /// Position in [`Tab::ALL`].
    pub fn index(self) -> usize {
        Tab::ALL.iter().position(|t| *t == self).unwrap_or(0)
    }
}

/// What keys currently mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Screen keys.
    Normal,
    /// Typing a `:` command.
    Command,
    /// The `?` help overlay is open.
    Help,
    /// `q` was pressed while a job runs: `y` quits (cancelling it), anything else stays.
    ConfirmQuit,
}

/// A line for the message bar.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// The text.
    pub text: String,
    /// Shown as an error.
    pub error: bool,
}

/// What a key asks the application to do.
#[derive(Debug, Clone, PartialEq)]
pub enum UiCommand {
    /// Run an action through the workbench (as a job; recorded in the session).
    Apply(Action),
    /// Cancel the running job.
    CancelJob,
    /// Leave (cancelling a running job).
    Quit,
    /// Open stored session number `index` of the listing for stepping through.
    OpenSession(usize),
    /// Re-verify stored session number `index` (as `replay --verify`), as a job.
    VerifySession(usize),
    /// Read the session listing again.
    RefreshSessions,
}

/// The TUI's state apart from the workbench. The application keeps the fields that mirror
/// the workbench (`job_running`, `starts`, `start`, `session_count`, ...) up to date.
#[derive(Debug, Clone)]
pub struct UiState {
    /// The screen shown.
    pub tab: Tab,
    /// What keys mean now.
    pub mode: Mode,
    /// The `:` prompt.
    pub input: Input,
    /// Prompt lines entered, oldest first.
    pub history: Vec<String>,
    /// Position while browsing the history with Up / Down.
    pub history_pos: Option<usize>,
    /// Completions of the prompt being cycled with Tab, and the one shown.
    pub completions: Vec<String>,
    /// Index into `completions` of the one shown.
    pub completion_idx: usize,
    /// The 3D camera of the Task and Plan screens.
    pub camera: Camera,
    /// The message bar.
    pub message: Option<Message>,
    /// Mirrors the application: a job (workbench action or verification) is running.
    pub job_running: bool,
    /// Mirrors the workbench: the loaded task's starts.
    pub starts: Vec<String>,
    /// Mirrors the workbench: the chosen start.
    pub start: Option<String>,
    /// Mirrors the listing: how many stored sessions there are.
    pub session_count: usize,
    /// The selected row of the session listing.
    pub session_sel: usize,
    /// Mirrors the application: records of the opened session (0: none opened).
    pub replay_len: usize,
    /// The record of the opened session shown.
    pub replay_pos: usize,
    /// Mirrors the plan: its steps (0: no plan).
    pub plan_len: usize,
    /// The step the Plan view's time slider is on.
    pub plan_cursor: usize,
    /// No actions: a stored session opened with `--replay`.
    pub read_only: bool,
}

impl Default for UiState {
    fn default() -> Self {
        UiState {
            tab: Tab::Task,
            mode: Mode::Normal,
            input: Input::default(),
            history: Vec::new(),
            history_pos: None,
            completions: Vec::new(),
            completion_idx: 0,
            camera: Camera::looking_at(Point3::origin(), 0.3),
            message: None,
            job_running: false,
            starts: Vec::new(),
            start: None,
            session_count: 0,
            session_sel: 0,
            replay_len: 0,
            replay_pos: 0,
            plan_len: 0,
            plan_cursor: 0,
            read_only: false,
        }
    }
}

/// Orbit step of one arrow key (rad).
pub const ORBIT_STEP: f64 = 0.12;
/// Zoom factor of one `+`.
pub const ZOOM_STEP: f64 = 0.8;

impl UiState {
    /// Set an informational message.
    pub fn info(&mut self, text: impl Into<String>) {
        self.message = Some(Message {
            text: text.into(),
            error: false,
        });
    }

    /// Set an error message.
    pub fn error(&mut self, text: impl Into<String>) {
        self.message = Some(Message {
            text: text.into(),
            error: true,
        });
    }

    /// The keys that apply now, for the status line.
    pub fn status_keys(&self) -> &'static str {
        match self.mode {
            Mode::Command => "Enter run  Tab complete  Up/Down history  Esc close",
            Mode::Help => "any key closes the help",
            Mode::ConfirmQuit => "a job is running: y quit (cancels it)  any other key stays",
            Mode::Normal => match self.tab {
                Tab::Task => {
                    "1-5/Tab screens  s next start  arrows/hjkl orbit  +/- zoom  : command  ? help  q quit"
                }
                Tab::Plan => {
                    "1-5/Tab screens  p plan  [ ] time  arrows/hjkl orbit  +/- zoom  : command  ? help  q quit"
                }
                Tab::Sessions if self.replay_len > 0 => {
                    "Left/Right step  Home/End  Esc close  v verify  : command  ? help  q quit"
                }
                Tab::Sessions => {
                    "Up/Down select  Enter open  v verify  r refresh  : command  ? help  q quit"
                }
                _ => "1-5/Tab screens  : command  ? help  q quit",
            },
        }
    }

    fn completions_for(&self, value: &str) -> Vec<String> {
        let lead = value.trim_start();
        if let Some(rest) = lead
            .strip_prefix("start ")
            .or_else(|| lead.strip_prefix("START "))
        {
            let rest = rest.trim_start();
            return self
                .starts
                .iter()
                .filter(|s| s.starts_with(rest))
                .map(|s| format!("start {s}"))
                .collect();
        }
        command::complete(value)
    }

    fn set_input(&mut self, text: &str) {
        self.input = Input::new(text.to_string());
    }
}

/// Handle one key: update the UI state and say what the application must do.
pub fn on_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    if key.kind == KeyEventKind::Release {
        return Vec::new();
    }
    let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
    if ctrl && key.code == KeyCode::Char('c') {
        return quit_or_confirm(ui);
    }
    match ui.mode {
        Mode::Help => {
            ui.mode = Mode::Normal;
            Vec::new()
        }
        Mode::ConfirmQuit => {
            ui.mode = Mode::Normal;
            if matches!(key.code, KeyCode::Char('y') | KeyCode::Char('Y')) {
                vec![UiCommand::Quit]
            } else {
                ui.info("not quitting; the job goes on");
                Vec::new()
            }
        }
        Mode::Command => command_key(ui, key),
        Mode::Normal => normal_key(ui, key),
    }
}

fn quit_or_confirm(ui: &mut UiState) -> Vec<UiCommand> {
    if ui.job_running {
        ui.mode = Mode::ConfirmQuit;
        Vec::new()
    } else {
        vec![UiCommand::Quit]
    }
}

fn command_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Esc => {
            ui.mode = Mode::Normal;
            ui.completions.clear();
            Vec::new()
        }
        KeyCode::Enter => {
            let text = ui.input.value().trim().to_string();
            ui.input.reset();
            ui.mode = Mode::Normal;
            ui.completions.clear();
            ui.history_pos = None;
            if text.is_empty() {
                return Vec::new();
            }
            if ui.history.last() != Some(&text) {
                ui.history.push(text.clone());
            }
            prompt_line(ui, &text)
        }
        KeyCode::Tab => {
            let current = ui.input.value().to_string();
            let cycling = ui.completions.get(ui.completion_idx) == Some(&current);
            if cycling && ui.completions.len() > 1 {
                ui.completion_idx = (ui.completion_idx + 1) % ui.completions.len();
            } else {
                ui.completions = ui.completions_for(&current);
                ui.completion_idx = 0;
            }
            match ui.completions.get(ui.completion_idx).cloned() {
                Some(c) => ui.set_input(&c),
                None => ui.info(format!("no completion of `{}`", current.trim())),
            }
            Vec::new()
        }
        KeyCode::Up | KeyCode::Down => {
            if ui.history.is_empty() {
                return Vec::new();
            }
            let last = ui.history.len() - 1;
            let pos = match (ui.history_pos, key.code == KeyCode::Up) {
                (None, true) => Some(last),
                (None, false) => None,
                (Some(p), true) => Some(p.saturating_sub(1)),
                (Some(p), false) if p < last => Some(p + 1),
                (Some(_), false) => None,
            };
            ui.history_pos = pos;
            let text = pos.map(|p| ui.history[p].clone()).unwrap_or_default();
            ui.set_input(&text);
            Vec::new()
        }
        KeyCode::Backspace if ui.input.value().is_empty() => {
            ui.mode = Mode::Normal;
            Vec::new()
        }
        _ => {
            ui.input.handle_event(&Event::Key(key));
            ui.completions.clear();
            Vec::new()
        }
    }
}

/// A line typed at the `:` prompt: the TUI's own words (`q`, `quit`, `tab NAME`), else a
/// command of the workbench's language.
fn prompt_line(ui: &mut UiState, text: &str) -> Vec<UiCommand> {
    let lower = text.to_ascii_lowercase();
    if lower == "q" || lower == "quit" {
        return quit_or_confirm(ui);
    }
    if lower == "cancel" {
        return vec![UiCommand::CancelJob];
    }
    if let Some(name) = lower.strip_prefix("tab ") {
        match Tab::ALL
            .iter()
            .find(|t| t.title().to_ascii_lowercase().starts_with(name.trim()))
        {
            Some(t) => ui.tab = *t,
            None => ui.error(format!(
                "no tab `{}`: task, plan, train, generalise, sessions",
                name.trim()
            )),
        }
        return Vec::new();
    }
    match command::parse_line(1, text) {
        Ok(Some(a)) => vec![UiCommand::Apply(a)],
        Ok(None) => Vec::new(),
        Err(e) => {
            ui.error(e.to_string());
            Vec::new()
        }
    }
}

fn normal_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    ui.message = None;
    match key.code {
        KeyCode::Char(c @ '1'..='5') => {
            ui.tab = Tab::ALL[(c as u8 - b'1') as usize];
            return Vec::new();
        }
        KeyCode::Tab => {
            ui.tab = Tab::ALL[(ui.tab.index() + 1) % Tab::ALL.len()];
            return Vec::new();
        }
        KeyCode::BackTab => {
            ui.tab = Tab::ALL[(ui.tab.index() + Tab::ALL.len() - 1) % Tab::ALL.len()];
            return Vec::new();
        }
        KeyCode::Char('?') => {
            ui.mode = Mode::Help;
            return Vec::new();
        }
        KeyCode::Char(':') => {
            ui.mode = Mode::Command;
            ui.input.reset();
            ui.completions.clear();
            ui.history_pos = None;
            return Vec::new();
        }
        KeyCode::Char('q') => return quit_or_confirm(ui),
        KeyCode::Esc if ui.job_running && !(ui.tab == Tab::Sessions && ui.replay_len > 0) => {
            return vec![UiCommand::CancelJob];
        }
        _ => {}
    }
    match ui.tab {
        Tab::Task | Tab::Plan => view_key(ui, key),
        Tab::Sessions => sessions_key(ui, key),
        _ => Vec::new(),
    }
}

fn view_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Left | KeyCode::Char('h') => ui.camera.orbit(-ORBIT_STEP, 0.0),
        KeyCode::Right | KeyCode::Char('l') => ui.camera.orbit(ORBIT_STEP, 0.0),
        KeyCode::Up | KeyCode::Char('k') => ui.camera.orbit(0.0, ORBIT_STEP),
        KeyCode::Down | KeyCode::Char('j') => ui.camera.orbit(0.0, -ORBIT_STEP),
        KeyCode::Char('+') | KeyCode::Char('=') => ui.camera.zoom(ZOOM_STEP),
        KeyCode::Char('-') => ui.camera.zoom(1.0 / ZOOM_STEP),
        KeyCode::Char('s') if ui.tab == Tab::Task => {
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
        KeyCode::Char('p') if ui.tab == Tab::Plan => {
            return vec![UiCommand::Apply(Action::Plan)];
        }
        KeyCode::Char('n') if ui.tab == Tab::Train => {
            return vec![UiCommand::Apply(Action::Ilqg { n: 1 })];
        }
        KeyCode::Char('{') if ui.tab == Tab::Plan => {
            ui.plan_cursor = ui.plan_cursor.saturating_sub(10)
        }
        KeyCode::Char('}') if ui.tab == Tab::Plan => {
            ui.plan_cursor = (ui.plan_cursor + 10).min(ui.plan_len.saturating_sub(1))
        }
        KeyCode::Char('[') if ui.tab == Tab::Plan => {
            ui.plan_cursor = ui.plan_cursor.saturating_sub(1)
        }
        KeyCode::Char(']') if ui.tab == Tab::Plan => {
            ui.plan_cursor = (ui.plan_cursor + 1).min(ui.plan_len.saturating_sub(1))
        }
        _ => {}
    }
    Vec::new()
}

fn sessions_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    if ui.replay_len > 0 {
        match key.code {
            KeyCode::Left | KeyCode::Char('h') | KeyCode::Up | KeyCode::Char('k') => {
                ui.replay_pos = ui.replay_pos.saturating_sub(1)
            }
            KeyCode::Right | KeyCode::Char('l') | KeyCode::Down | KeyCode::Char('j') => {
                ui.replay_pos = (ui.replay_pos + 1).min(ui.replay_len - 1)
            }
            KeyCode::Home => ui.replay_pos = 0,
            KeyCode::End => ui.replay_pos = ui.replay_len - 1,
            KeyCode::Esc | KeyCode::Backspace => {
                ui.replay_len = 0;
                ui.replay_pos = 0;
            }
            KeyCode::Char('v') if ui.session_count > 0 => {
                return vec![UiCommand::VerifySession(ui.session_sel)];
            }
            _ => {}
        }
        return Vec::new();
    }
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.session_sel = ui.session_sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => {
            ui.session_sel = (ui.session_sel + 1).min(ui.session_count.saturating_sub(1))
        }
        KeyCode::Home => ui.session_sel = 0,
        KeyCode::End => ui.session_sel = ui.session_count.saturating_sub(1),
        KeyCode::Enter if ui.session_count > 0 => {
            return vec![UiCommand::OpenSession(ui.session_sel)];
        }
        KeyCode::Char('v') if ui.session_count > 0 => {
            return vec![UiCommand::VerifySession(ui.session_sel)];
        }
        KeyCode::Char('r') => return vec![UiCommand::RefreshSessions],
        _ => {}
    }
    Vec::new()
}
