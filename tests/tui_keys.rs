//! Key sequences and the Actions (and UI changes) they produce, without a terminal.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use fitbench::tui::{Mode, Tab, UiCommand, UiState, on_key};
use fitbench::workbench::{Action, ParamValue};

fn k(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn typed(ui: &mut UiState, s: &str) -> Vec<UiCommand> {
    let mut out = Vec::new();
    for c in s.chars() {
        out.extend(on_key(ui, k(KeyCode::Char(c))));
    }
    out
}

fn peg_ui() -> UiState {
    UiState {
        starts: vec!["easy".into(), "hard".into()],
        ..UiState::default()
    }
}

#[test]
fn command_line_issues_the_parsed_action() {
    let mut ui = peg_ui();
    assert!(typed(&mut ui, ":set kp 60").is_empty());
    assert_eq!(ui.mode, Mode::Command);
    assert_eq!(ui.input.value(), "set kp 60");
    let cmds = on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(
        cmds,
        [UiCommand::Apply(Action::SetParam {
            name: "kp".into(),
            value: ParamValue::Real(60.0)
        })]
    );
    assert_eq!(ui.mode, Mode::Normal);
    assert_eq!(ui.history, ["set kp 60"]);
    // A bad line is an error message, not an action.
    typed(&mut ui, ":set kp banana");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert!(
        ui.message
            .as_ref()
            .is_some_and(|m| m.error && m.text.contains("kp"))
    );
}

#[test]
fn task_by_name_or_path_and_the_start_key() {
    let mut ui = peg_ui();
    typed(&mut ui, ":task ./tasks/mine/task.toml");
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Enter)),
        [UiCommand::Apply(Action::LoadTask {
            task: "./tasks/mine/task.toml".into()
        })]
    );
    // `s` cycles the starts from the current one.
    ui.start = Some("easy".into());
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('s'))),
        [UiCommand::Apply(Action::SetStart {
            start: "hard".into()
        })]
    );
    ui.start = Some("hard".into());
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('s'))),
        [UiCommand::Apply(Action::SetStart {
            start: "easy".into()
        })]
    );
}

#[test]
fn tab_completes_and_cycles_and_history_recalls() {
    let mut ui = peg_ui();
    typed(&mut ui, ":st");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.input.value(), "start ");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.input.value(), "start hard");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Enter));
    typed(&mut ui, ":set kd 4");
    on_key(&mut ui, k(KeyCode::Enter));
    on_key(&mut ui, k(KeyCode::Char(':')));
    on_key(&mut ui, k(KeyCode::Up));
    assert_eq!(ui.input.value(), "set kd 4");
    on_key(&mut ui, k(KeyCode::Up));
    assert_eq!(ui.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.input.value(), "set kd 4");
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.input.value(), "");
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.mode, Mode::Normal);
}

#[test]
fn tabs_help_orbit_and_zoom() {
    let mut ui = peg_ui();
    on_key(&mut ui, k(KeyCode::Char('5')));
    assert_eq!(ui.tab, Tab::Sessions);
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.tab, Tab::Task);
    on_key(&mut ui, k(KeyCode::BackTab));
    assert_eq!(ui.tab, Tab::Sessions);
    on_key(&mut ui, k(KeyCode::Char('1')));
    on_key(&mut ui, k(KeyCode::Char('?')));
    assert_eq!(ui.mode, Mode::Help);
    on_key(&mut ui, k(KeyCode::Char('x')));
    assert_eq!(ui.mode, Mode::Normal);
    let c0 = ui.camera;
    on_key(&mut ui, k(KeyCode::Char('l')));
    on_key(&mut ui, k(KeyCode::Right));
    assert!((ui.camera.yaw - (c0.yaw + 0.24).rem_euclid(std::f64::consts::TAU)).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('k')));
    assert!((ui.camera.pitch - (c0.pitch + 0.12)).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('+')));
    assert!((ui.camera.half_width - c0.half_width * 0.8).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('-')));
    assert!((ui.camera.half_width - c0.half_width).abs() < 1e-12);
}

#[test]
fn plan_key_and_time_slider() {
    let mut ui = peg_ui();
    on_key(&mut ui, k(KeyCode::Char('2')));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('p'))),
        [UiCommand::Apply(Action::Plan)]
    );
    ui.plan_len = 100;
    on_key(&mut ui, k(KeyCode::Char('}')));
    on_key(&mut ui, k(KeyCode::Char(']')));
    assert_eq!(ui.plan_cursor, 11);
    for _ in 0..20 {
        on_key(&mut ui, k(KeyCode::Char('}')));
    }
    assert_eq!(ui.plan_cursor, 99);
    on_key(&mut ui, k(KeyCode::Char('[')));
    assert_eq!(ui.plan_cursor, 98);
    // `p` elsewhere is not a plan.
    on_key(&mut ui, k(KeyCode::Char('1')));
    assert!(on_key(&mut ui, k(KeyCode::Char('p'))).is_empty());
}

#[test]
fn quit_asks_first_while_a_job_runs() {
    let mut ui = peg_ui();
    assert_eq!(on_key(&mut ui, k(KeyCode::Char('q'))), [UiCommand::Quit]);
    ui.job_running = true;
    assert!(on_key(&mut ui, k(KeyCode::Char('q'))).is_empty());
    assert_eq!(ui.mode, Mode::ConfirmQuit);
    assert!(on_key(&mut ui, k(KeyCode::Char('n'))).is_empty());
    assert_eq!(ui.mode, Mode::Normal);
    on_key(&mut ui, k(KeyCode::Char('q')));
    assert_eq!(on_key(&mut ui, k(KeyCode::Char('y'))), [UiCommand::Quit]);
    // Esc cancels the job; `:q` behaves like `q`.
    assert_eq!(on_key(&mut ui, k(KeyCode::Esc)), [UiCommand::CancelJob]);
    typed(&mut ui, ":q");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert_eq!(ui.mode, Mode::ConfirmQuit);
}

#[test]
fn sessions_select_open_step_and_verify() {
    let mut ui = peg_ui();
    ui.session_count = 3;
    on_key(&mut ui, k(KeyCode::Char('5')));
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.session_sel, 2);
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Enter)),
        [UiCommand::OpenSession(2)]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('v'))),
        [UiCommand::VerifySession(2)]
    );
    // The app opens it: 4 records; step through them.
    ui.replay_len = 4;
    on_key(&mut ui, k(KeyCode::End));
    assert_eq!(ui.replay_pos, 3);
    on_key(&mut ui, k(KeyCode::Left));
    assert_eq!(ui.replay_pos, 2);
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.replay_len, 0);
}
