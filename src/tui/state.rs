//! The TUI's own state (tab, mode, the prompt, the messages, and one field per screen whose
//! type its module in [`super::views`] holds) and the pure key handler: [`on_key`] turns a key
//! into [`UiCommand`]s without touching a terminal or the workbench, so every key sequence can
//! be tested. It handles the keys every screen shares and hands the rest to the screen's
//! module.

use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use tui_input::Input;
use tui_input::backend::crossterm::EventHandler;

use super::view3d::View3d;
use super::views::{
    GeneralizeState, PlanState, SessionsState, TrainState, edit_key, generalize_key, plan_key,
    sessions_key, setup_edit_key, task_key, train_key,
};
use crate::workbench::{Action, PARAMS, ParamValue, command};

/// The screens, in tab order (number keys 1 to 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// The task: parts, fit, robot, wireframe.
    Task,
    /// The geometric plan.
    Plan,
    /// Policy search (iLQG).
    Train,
    /// Generalization to new placements.
    Generalize,
    /// Stored sessions and replay.
    Sessions,
}

impl Tab {
    /// Every tab in order.
    pub const ALL: [Tab; 5] = [
        Tab::Task,
        Tab::Plan,
        Tab::Train,
        Tab::Generalize,
        Tab::Sessions,
    ];

    /// The tab's title.
    pub fn title(self) -> &'static str {
        match self {
            Tab::Task => "Task",
            Tab::Plan => "Plan",
            Tab::Train => "Train",
            Tab::Generalize => "Generalize",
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
    /// The message log overlay (`m`, `:messages`) is open.
    Messages,
    /// `q` was pressed while a job runs: `y` quits (cancelling it), anything else stays.
    ConfirmQuit,
    /// Typing a value for the selected parameter of the Train screen's editor.
    EditParam,
    /// Typing a value for the selected row of the Generalize screen's editor.
    EditSetup,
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
    /// Say which actions wait behind the running job.
    ShowQueue,
    /// Drop the actions waiting behind the running job.
    ClearQueue,
}

/// The `:` prompt, which the editors' value prompts share: the line typed, its history and
/// its Tab completions.
#[derive(Debug, Clone, Default)]
pub struct Prompt {
    /// The line being typed.
    pub input: Input,
    /// Prompt lines entered, oldest first.
    pub history: Vec<String>,
    /// Position while browsing the history with Up / Down (`None`: not browsing).
    pub history_pos: Option<usize>,
    /// Completions of the prompt being cycled with Tab.
    pub completions: Vec<String>,
    /// Index into `completions` of the one shown.
    pub completion_idx: usize,
}

impl Prompt {
    /// Put `text` on the prompt, the cursor at its end.
    pub fn set_text(&mut self, text: &str) {
        self.input = Input::new(text.to_string());
    }
}

/// The messages: the bar under the screen, the session's log and the overlays' scroll.
#[derive(Debug, Clone, Default)]
pub struct Messages {
    /// The message bar (`None`: empty).
    pub current: Option<Message>,
    /// Every message of the session, oldest first (the last [`LOG_CAP`]).
    pub log: Vec<Message>,
    /// The first line shown of the help or message overlay (an index into its lines).
    pub overlay_scroll: usize,
}

/// The TUI's state apart from the workbench: what every screen shares, and one field per
/// screen for that screen's own. The application keeps the fields that mirror the workbench
/// (`job_running`, `starts`, `start`, `sessions.count`, ...) up to date.
#[derive(Debug, Clone)]
pub struct UiState {
    /// The screen shown.
    pub tab: Tab,
    /// What keys mean now.
    pub mode: Mode,
    /// Mirrors the application: a job (workbench action or verification) is running.
    pub job_running: bool,
    /// Mirrors the workbench: the loaded task's starts.
    pub starts: Vec<String>,
    /// Mirrors the workbench: the chosen start.
    pub start: Option<String>,
    /// No actions: a stored session opened with `--replay`.
    pub read_only: bool,
    /// The `:` prompt.
    pub prompt: Prompt,
    /// The message bar and log.
    pub messages: Messages,
    /// The 3D camera of the Task and Plan screens.
    pub view3d: View3d,
    /// The Plan screen's time slider.
    pub plan: PlanState,
    /// The Train screen's parameter editor.
    pub train: TrainState,
    /// The Generalize screen's editor.
    pub generalize: GeneralizeState,
    /// The Sessions screen's listing and opened session.
    pub sessions: SessionsState,
}

impl Default for UiState {
    fn default() -> Self {
        UiState {
            tab: Tab::Task,
            mode: Mode::Normal,
            job_running: false,
            starts: Vec::new(),
            start: None,
            read_only: false,
            prompt: Prompt::default(),
            messages: Messages::default(),
            view3d: View3d::default(),
            plan: PlanState::default(),
            train: TrainState::default(),
            generalize: GeneralizeState::default(),
            sessions: SessionsState::default(),
        }
    }
}

/// Messages the log keeps (the oldest go first).
pub const LOG_CAP: usize = 1000;

/// One line of the help overlay: a heading, or a key or command with what it does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HelpLine {
    /// A section's title.
    Heading(String),
    /// Keys (or a command's usage) and what they do.
    Entry(String, String),
}

impl UiState {
    /// Set an informational message.
    pub fn info(&mut self, text: impl Into<String>) {
        self.say(text.into(), false);
    }

    /// Set an error message.
    pub fn error(&mut self, text: impl Into<String>) {
        self.say(text.into(), true);
    }

    fn say(&mut self, text: String, error: bool) {
        let m = Message { text, error };
        if self.messages.log.len() == LOG_CAP {
            self.messages.log.remove(0);
        }
        self.messages.log.push(m.clone());
        self.messages.current = Some(m);
    }

    /// The help overlay's lines: the keys of the screen shown, those of every screen, the
    /// commands of the language and the parameters.
    pub fn help_lines(&self) -> Vec<HelpLine> {
        let entry = |k: &str, d: &str| HelpLine::Entry(k.to_string(), d.to_string());
        let mut out = vec![HelpLine::Heading(format!("{} screen", self.tab.title()))];
        out.extend(self.screen_keys().iter().map(|(k, d)| entry(k, d)));
        out.push(HelpLine::Heading("every screen".into()));
        for (k, d) in [
            (
                "1-5, Tab",
                "screens: Task, Plan, Train, Generalize, Sessions",
            ),
            (":", "command line (Tab completes, Up/Down history)"),
            ("x, Esc", "cancel the running job"),
            ("m, :messages", "every message of the session"),
            (
                ":queue [clear]",
                "the actions waiting behind the running job (in turn; clear drops them)",
            ),
            ("?, :help [WORD]", "this help (at a command or parameter)"),
            ("q, :q", "quit (asks first while a job runs)"),
        ] {
            out.push(entry(k, d));
        }
        out.push(HelpLine::Heading("commands".into()));
        out.extend(
            command::COMMANDS
                .iter()
                .map(|c| entry(&format!(":{}", c.usage), c.doc)),
        );
        out.push(HelpLine::Heading("parameters (:set NAME VALUE)".into()));
        out.extend(PARAMS.iter().map(|p| {
            entry(
                p.name,
                &format!(
                    "{} ({}, {}, default {})",
                    p.doc,
                    p.unit,
                    p.range(),
                    p.default_value()
                ),
            )
        }));
        out
    }

    /// The help's line for `word` (a command or a parameter), if it has one.
    pub fn help_line_of(&self, word: &str) -> Option<usize> {
        let w = word.trim().to_ascii_lowercase();
        self.help_lines().iter().position(|l| match l {
            HelpLine::Entry(k, _) => {
                let k = k.trim_start_matches(':');
                k == w || k.split_whitespace().next() == Some(w.as_str())
            }
            HelpLine::Heading(_) => false,
        })
    }

    /// The keys that apply now, for the status line.
    pub fn status_keys(&self) -> &'static str {
        match self.mode {
            Mode::Command => "Enter run  Tab complete  Up/Down history  Esc close",
            Mode::Help | Mode::Messages => "↑↓ PgUp PgDn Home End scroll  any other key closes",
            Mode::ConfirmQuit => "a job is running: y quit (cancels it)  any other key stays",
            Mode::EditParam | Mode::EditSetup => "type the value  Enter set  Esc leave it as it is",
            Mode::Normal => match self.tab {
                Tab::Task => {
                    "1-5/Tab screens  s next start  arrows/hjkl orbit  +/- zoom  0 reset  : command  ? help  q quit"
                }
                Tab::Plan => {
                    "1-5/Tab screens  p plan  [ ] time  arrows/hjkl orbit  +/- zoom  0 reset  : command  ? help  q quit"
                }
                Tab::Train => {
                    "↑↓ ←→ Enter edit params  r train  n iterate  e eval  x cancel  ? help  q quit"
                }
                Tab::Generalize => {
                    "↑↓ ←→ Enter edit the run  g generalize  x cancel  1-5 screens  ? help  q quit"
                }
                Tab::Sessions if self.sessions.replay_len > 0 => {
                    "Left/Right step  Home/End  Esc close  v verify  : command  ? help  q quit"
                }
                Tab::Sessions => {
                    "Up/Down select  Enter open  v verify  r refresh  : command  ? help  q quit"
                }
            },
        }
    }

    /// The keys of the screen shown, for the `?` help: (keys, what they do).
    pub fn screen_keys(&self) -> &'static [(&'static str, &'static str)] {
        match self.tab {
            Tab::Task => &[
                ("s", "the next start of the task"),
                ("arrows, hjkl", "orbit the view about the scene's centre"),
                ("+ -", "zoom in, out"),
                ("0", "the view as on load: centred, the whole scene fitted"),
                (
                    ":task NAME|PATH",
                    "load another task (built-in name or a task.toml)",
                ),
            ],
            Tab::Plan => &[
                ("p", "plan from the chosen start (a job)"),
                ("[ ]", "time slider one step back, forward"),
                ("{ }", "time slider ten steps back, forward"),
                ("arrows, hjkl", "orbit the view; + and - zoom; 0 resets it"),
                (":set seed N", "then p: replan with another seed"),
            ],
            Tab::Train => &[
                ("Up/Down, k j", "select a parameter of the editor"),
                (
                    "Left/Right, h l",
                    "step it down, up (a choice cycles); Shift: 10 steps",
                ),
                (
                    "Enter",
                    "type a value for it (Enter sets it, Esc leaves it)",
                ),
                (
                    "r",
                    "train: from scratch to success or max_iterations (plans first)",
                ),
                ("n", "one more iLQG iteration (ilqg 1)"),
                (
                    "e",
                    "eval: the noise-free rollout of the current controller",
                ),
            ],
            Tab::Generalize => &[
                ("Up/Down, k j", "select a row of the run's editor"),
                (
                    "Left/Right, h l",
                    "step it down, up (task and policy cycle); Shift: 10 steps",
                ),
                (
                    "Enter",
                    "type a value for it (a task: a built-in name or a task.toml)",
                ),
                (
                    "g",
                    "start the run: generalize train=N test=N policy=P (a job)",
                ),
                ("x, Esc", "cancel the run"),
                (
                    "task, seed, iters",
                    "are the workbench's: changing one issues task or set",
                ),
            ],
            Tab::Sessions if self.sessions.replay_len > 0 => &[
                ("Left/Right, h l", "the previous, next recorded action"),
                ("Home End", "the first, last recorded action"),
                (
                    "v",
                    "re-verify the session (replay --verify, a job; x cancels it)",
                ),
                ("Esc", "close the session"),
            ],
            Tab::Sessions => &[
                ("Up/Down, k j", "select a stored session"),
                ("Enter", "open it: step through its recorded outcomes"),
                ("v", "re-verify it (replay --verify, a job; x cancels it)"),
                ("r", "read the listing again"),
            ],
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
            let n = ui.help_lines().len();
            overlay_key(ui, key, n);
            Vec::new()
        }
        Mode::Messages => {
            let n = ui.messages.log.len();
            overlay_key(ui, key, n);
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
        Mode::EditParam => edit_key(ui, key),
        Mode::EditSetup => setup_edit_key(ui, key),
        Mode::Normal => normal_key(ui, key),
    }
}

/// A key on the help or the message overlay of `n` lines: the arrows, j and k, the page
/// keys, Home and End scroll it; any other key closes it.
fn overlay_key(ui: &mut UiState, key: KeyEvent, n: usize) {
    let last = n.saturating_sub(1);
    let s = ui.messages.overlay_scroll.min(last);
    ui.messages.overlay_scroll = match key.code {
        KeyCode::Up | KeyCode::Char('k') => s.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => (s + 1).min(last),
        KeyCode::PageUp => s.saturating_sub(10),
        KeyCode::PageDown => (s + 10).min(last),
        KeyCode::Home => 0,
        KeyCode::End => last,
        _ => {
            ui.mode = Mode::Normal;
            s
        }
    };
}

/// Open the message log at its newest messages.
fn open_messages(ui: &mut UiState) {
    ui.mode = Mode::Messages;
    ui.messages.overlay_scroll = ui.messages.log.len().saturating_sub(1);
}

/// Open the help, at the line of `word` when it names a command or parameter.
fn open_help(ui: &mut UiState, word: Option<&str>) {
    ui.mode = Mode::Help;
    ui.messages.overlay_scroll = 0;
    if let Some(w) = word {
        match ui.help_line_of(w) {
            Some(i) => ui.messages.overlay_scroll = i,
            None => {
                ui.mode = Mode::Normal;
                ui.error(format!(
                    "no command or parameter `{w}`: `:help` lists them all"
                ));
            }
        }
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
            ui.prompt.completions.clear();
            Vec::new()
        }
        KeyCode::Enter => {
            let text = ui.prompt.input.value().trim().to_string();
            ui.prompt.input.reset();
            ui.mode = Mode::Normal;
            ui.prompt.completions.clear();
            ui.prompt.history_pos = None;
            if text.is_empty() {
                return Vec::new();
            }
            if ui.prompt.history.last() != Some(&text) {
                ui.prompt.history.push(text.clone());
            }
            prompt_line(ui, &text)
        }
        KeyCode::Tab => {
            let current = ui.prompt.input.value().to_string();
            let cycling = ui.prompt.completions.get(ui.prompt.completion_idx) == Some(&current);
            if cycling && ui.prompt.completions.len() > 1 {
                ui.prompt.completion_idx =
                    (ui.prompt.completion_idx + 1) % ui.prompt.completions.len();
            } else {
                ui.prompt.completions = ui.completions_for(&current);
                ui.prompt.completion_idx = 0;
            }
            match ui.prompt.completions.get(ui.prompt.completion_idx).cloned() {
                Some(c) => ui.prompt.set_text(&c),
                None => ui.info(format!("no completion of `{}`", current.trim())),
            }
            Vec::new()
        }
        KeyCode::Up | KeyCode::Down => {
            if ui.prompt.history.is_empty() {
                return Vec::new();
            }
            let last = ui.prompt.history.len() - 1;
            let pos = match (ui.prompt.history_pos, key.code == KeyCode::Up) {
                (None, true) => Some(last),
                (None, false) => None,
                (Some(p), true) => Some(p.saturating_sub(1)),
                (Some(p), false) if p < last => Some(p + 1),
                (Some(_), false) => None,
            };
            ui.prompt.history_pos = pos;
            let text = pos
                .map(|p| ui.prompt.history[p].clone())
                .unwrap_or_default();
            ui.prompt.set_text(&text);
            Vec::new()
        }
        KeyCode::Backspace if ui.prompt.input.value().is_empty() => {
            ui.mode = Mode::Normal;
            Vec::new()
        }
        _ => {
            ui.prompt.input.handle_event(&Event::Key(key));
            ui.prompt.completions.clear();
            Vec::new()
        }
    }
}

/// A line typed at the `:` prompt: the TUI's own words (`q`, `quit`, `tab NAME`), else a
/// command of the workbench's language. The editors' ways to quit work too (`:wq`, `:x`,
/// `:qa`, `exit`: the session is written as it goes, so they all mean `q`; `:q!` quits without
/// asking, cancelling a running job).
fn prompt_line(ui: &mut UiState, text: &str) -> Vec<UiCommand> {
    let lower = text.to_ascii_lowercase();
    if matches!(
        lower.as_str(),
        "q" | "quit" | "exit" | "wq" | "x" | "qa" | "wqa" | "xa"
    ) {
        return quit_or_confirm(ui);
    }
    if matches!(lower.as_str(), "q!" | "qa!" | "quit!") {
        return vec![UiCommand::Quit];
    }
    if lower == "cancel" {
        return vec![UiCommand::CancelJob];
    }
    if lower == "queue" {
        return vec![UiCommand::ShowQueue];
    }
    if matches!(lower.as_str(), "queue clear" | "clear") {
        return vec![UiCommand::ClearQueue];
    }
    if matches!(lower.as_str(), "messages" | "msgs" | "log") {
        open_messages(ui);
        return Vec::new();
    }
    if lower == "help" || lower.starts_with("help ") {
        let word = lower
            .strip_prefix("help")
            .map(str::trim)
            .filter(|w| !w.is_empty());
        open_help(ui, word);
        return Vec::new();
    }
    if let Some(name) = lower.strip_prefix("tab ") {
        match Tab::ALL
            .iter()
            .find(|t| t.title().to_ascii_lowercase().starts_with(name.trim()))
        {
            Some(t) => ui.tab = *t,
            None => ui.error(format!(
                "no tab `{}`: task, plan, train, generalize, sessions",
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
    ui.messages.current = None;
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
            open_help(ui, None);
            return Vec::new();
        }
        KeyCode::Char('m') => {
            open_messages(ui);
            return Vec::new();
        }
        KeyCode::Char(':') => {
            ui.mode = Mode::Command;
            ui.prompt.input.reset();
            ui.prompt.completions.clear();
            ui.prompt.history_pos = None;
            return Vec::new();
        }
        KeyCode::Char('q') => return quit_or_confirm(ui),
        KeyCode::Esc
            if ui.job_running && !(ui.tab == Tab::Sessions && ui.sessions.replay_len > 0) =>
        {
            return vec![UiCommand::CancelJob];
        }
        KeyCode::Char('x') => return vec![UiCommand::CancelJob],
        _ => {}
    }
    match ui.tab {
        Tab::Task => task_key(ui, key),
        Tab::Plan => plan_key(ui, key),
        Tab::Train => train_key(ui, key),
        Tab::Generalize => generalize_key(ui, key),
        Tab::Sessions => sessions_key(ui, key),
    }
}

/// A value typed at a prompt: the name of what it sets, the value, and the current value if
/// there is one.
pub(crate) type PromptValue = (&'static str, ParamValue, Option<ParamValue>);

/// Typing a value at a prompt: Esc leaves it as it is; Enter reads the text with `parse`,
/// closes the prompt and `apply`s the value unless it is the current one already; a message
/// from `parse` is shown and the prompt stays open to correct it.
pub(crate) fn value_prompt_key(
    ui: &mut UiState,
    key: KeyEvent,
    parse: impl FnOnce(&UiState, &str) -> Result<PromptValue, String>,
    apply: fn(&mut UiState, &str, ParamValue) -> Vec<UiCommand>,
) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Esc => {
            ui.mode = Mode::Normal;
            ui.prompt.input.reset();
        }
        KeyCode::Enter => {
            let text = ui.prompt.input.value().trim().to_string();
            match parse(ui, &text) {
                Ok((name, v, current)) => {
                    ui.mode = Mode::Normal;
                    ui.prompt.input.reset();
                    if current.as_ref() != Some(&v) {
                        return apply(ui, name, v);
                    }
                    ui.info(format!("{name} is {v} already"));
                }
                Err(e) => ui.error(e),
            }
        }
        _ => {
            ui.prompt.input.handle_event(&Event::Key(key));
        }
    }
    Vec::new()
}
