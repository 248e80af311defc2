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
    assert_eq!(ui.prompt.input.value(), "set kp 60");
    let cmds = on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(
        cmds,
        [UiCommand::Apply(Action::SetParam {
            name: "kp".into(),
            value: ParamValue::Real(60.0)
        })]
    );
    assert_eq!(ui.mode, Mode::Normal);
    assert_eq!(ui.prompt.history, ["set kp 60"]);
    // A bad line is an error message, not an action.
    typed(&mut ui, ":set kp banana");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert!(
        ui.messages
            .current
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
    assert_eq!(ui.prompt.input.value(), "start ");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.prompt.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.prompt.input.value(), "start hard");
    on_key(&mut ui, k(KeyCode::Tab));
    assert_eq!(ui.prompt.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Enter));
    typed(&mut ui, ":set kd 4");
    on_key(&mut ui, k(KeyCode::Enter));
    on_key(&mut ui, k(KeyCode::Char(':')));
    on_key(&mut ui, k(KeyCode::Up));
    assert_eq!(ui.prompt.input.value(), "set kd 4");
    on_key(&mut ui, k(KeyCode::Up));
    assert_eq!(ui.prompt.input.value(), "start easy");
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.prompt.input.value(), "set kd 4");
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.prompt.input.value(), "");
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
    let c0 = ui.view3d.camera;
    on_key(&mut ui, k(KeyCode::Char('l')));
    on_key(&mut ui, k(KeyCode::Right));
    assert!(
        (ui.view3d.camera.yaw - (c0.yaw + 0.24).rem_euclid(std::f64::consts::TAU)).abs() < 1e-12
    );
    on_key(&mut ui, k(KeyCode::Char('k')));
    assert!((ui.view3d.camera.pitch - (c0.pitch + 0.12)).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('+')));
    assert!((ui.view3d.camera.zoom - c0.zoom / 0.8).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('-')));
    assert!((ui.view3d.camera.zoom - c0.zoom).abs() < 1e-12);
    on_key(&mut ui, k(KeyCode::Char('+')));
    on_key(&mut ui, k(KeyCode::Char('0')));
    assert_eq!(ui.view3d.camera, ui.view3d.home, "0 resets the view");
}

#[test]
fn plan_key_and_time_slider() {
    let mut ui = peg_ui();
    on_key(&mut ui, k(KeyCode::Char('2')));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('p'))),
        [UiCommand::Apply(Action::Plan)]
    );
    ui.plan.len = 100;
    on_key(&mut ui, k(KeyCode::Char('}')));
    on_key(&mut ui, k(KeyCode::Char(']')));
    assert_eq!(ui.plan.cursor, 11);
    for _ in 0..20 {
        on_key(&mut ui, k(KeyCode::Char('}')));
    }
    assert_eq!(ui.plan.cursor, 99);
    on_key(&mut ui, k(KeyCode::Char('[')));
    assert_eq!(ui.plan.cursor, 98);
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
    // The editors' words mean the same (the session is written as it goes); `:q!` does not ask.
    for word in [":wq", ":x", ":qa", ":exit", ":QUIT"] {
        on_key(&mut ui, k(KeyCode::Char('n')));
        typed(&mut ui, word);
        assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty(), "{word}");
        assert_eq!(ui.mode, Mode::ConfirmQuit, "{word}");
    }
    on_key(&mut ui, k(KeyCode::Char('n')));
    typed(&mut ui, ":q!");
    assert_eq!(on_key(&mut ui, k(KeyCode::Enter)), [UiCommand::Quit]);
    ui.job_running = false;
    typed(&mut ui, ":wq");
    assert_eq!(on_key(&mut ui, k(KeyCode::Enter)), [UiCommand::Quit]);
}

#[test]
fn sessions_select_open_step_and_verify() {
    let mut ui = peg_ui();
    ui.sessions.count = 3;
    on_key(&mut ui, k(KeyCode::Char('5')));
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.sessions.sel, 2);
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Enter)),
        [UiCommand::OpenSession(2)]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('v'))),
        [UiCommand::VerifySession(2)]
    );
    // The app opens it: 4 records; step through them.
    ui.sessions.replay_len = 4;
    on_key(&mut ui, k(KeyCode::End));
    assert_eq!(ui.sessions.replay_pos, 3);
    on_key(&mut ui, k(KeyCode::Left));
    assert_eq!(ui.sessions.replay_pos, 2);
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.sessions.replay_len, 0);
}

fn train_ui() -> UiState {
    let mut ui = peg_ui();
    on_key(&mut ui, k(KeyCode::Char('3')));
    assert_eq!(ui.tab, Tab::Train);
    ui
}

fn set(name: &str, value: ParamValue) -> UiCommand {
    UiCommand::Apply(Action::SetParam {
        name: name.into(),
        value,
    })
}

#[test]
fn train_keys_run_step_evaluate_and_cancel() {
    let mut ui = train_ui();
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('r'))),
        [UiCommand::Apply(Action::train(None, None))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('n'))),
        [UiCommand::Apply(Action::ilqg(1))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('e'))),
        [UiCommand::Apply(Action::Eval)]
    );
    ui.job_running = true;
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('x'))),
        [UiCommand::CancelJob]
    );
    // The training keys belong to the Train screen: `r` on the Sessions screen refreshes.
    on_key(&mut ui, k(KeyCode::Char('5')));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('r'))),
        [UiCommand::RefreshSessions]
    );
    on_key(&mut ui, k(KeyCode::Char('1')));
    assert!(on_key(&mut ui, k(KeyCode::Char('n'))).is_empty());
}

#[test]
fn the_editor_issues_set_with_the_stepped_or_typed_value() {
    let mut ui = train_ui();
    // kp 50: Right steps by half its decade, twice adds up before the workbench answers.
    assert_eq!(ui.train.params.kp, 50.0);
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Right)),
        [set("kp", ParamValue::Real(55.0))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('l'))),
        [set("kp", ParamValue::Real(60.0))]
    );
    // Shift steps ten times.
    assert_eq!(
        on_key(&mut ui, KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT)),
        [set("kp", ParamValue::Real(10.0))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("kp", ParamValue::Real(9.5))]
    );
    // Down to samples (the 6th row): whole numbers step by one.
    for _ in 0..5 {
        assert!(on_key(&mut ui, k(KeyCode::Down)).is_empty());
    }
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("samples", ParamValue::Integer(4))]
    );
    // Enter types a value: what is there is replaced, Enter issues the set.
    on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(ui.mode, Mode::EditParam);
    assert_eq!(ui.prompt.input.value(), "4");
    on_key(&mut ui, k(KeyCode::Backspace));
    assert!(typed(&mut ui, "12").is_empty());
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Enter)),
        [set("samples", ParamValue::Integer(12))]
    );
    assert_eq!(ui.mode, Mode::Normal);
    assert_eq!(ui.train.params.samples, 12);
    // A bad value is the workbench's error (name, value, range), no action, and the prompt
    // stays open to correct it; Esc leaves the value as it was.
    on_key(&mut ui, k(KeyCode::Enter));
    on_key(&mut ui, k(KeyCode::Backspace));
    on_key(&mut ui, k(KeyCode::Backspace));
    typed(&mut ui, "500");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    let m = ui.messages.current.clone().expect("an error");
    assert!(
        m.error
            && m.text.contains("samples")
            && m.text.contains("500")
            && m.text.contains("1..=100"),
        "{m:?}"
    );
    assert_eq!(ui.mode, Mode::EditParam);
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.mode, Mode::Normal);
    assert_eq!(ui.train.params.samples, 12);
    // The method cycles through its choices; End is the last row.
    on_key(&mut ui, k(KeyCode::End));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Right)),
        [set("method", ParamValue::Choice("ilqg".into()))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("method", ParamValue::Choice("mp-ilqg".into()))]
    );
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("method", ParamValue::Choice("pd-warm".into()))]
    );
    // A value at the end of its range goes no further and says so.
    on_key(&mut ui, k(KeyCode::Home));
    ui.train.params.kp = 10000.0;
    assert!(on_key(&mut ui, k(KeyCode::Right)).is_empty());
    assert!(
        ui.messages
            .current
            .as_ref()
            .is_some_and(|m| m.text.contains("top"))
    );
}

#[test]
fn real_steps_land_on_round_values_and_stay_in_range() {
    use fitbench::tui::views::step_value;
    use fitbench::workbench::param_info;
    let step = |name: &str, x: f64, up: bool| match step_value(
        &param_info(name).unwrap().kind,
        &ParamValue::Real(x),
        up,
        1,
    ) {
        ParamValue::Real(v) => v,
        v => panic!("{v:?}"),
    };
    assert_eq!(step("kl_step", 0.2, true), 0.25);
    assert_eq!(step("kl_step", 0.25, true), 0.3);
    assert_eq!(step("kl_step", 0.1, false), 0.095);
    assert_eq!(
        step("kl_step", 0.001, false),
        0.001,
        "the bottom of the range"
    );
    assert_eq!(step("alpha", 1e-5, true), 1.5e-5);
    assert_eq!(step("kd", 9.0, true), 9.5);
    assert_eq!(step("kd", 10.0, false), 9.5);
    assert_eq!(
        step("kp", 0.0, true),
        100.0,
        "from 0: a hundredth of the range"
    );
    assert_eq!(step("kp", 9999.0, true), 10000.0, "the top of the range");
    assert_eq!(step("fixed_pos_mm", 0.0, false), 0.0);
}

#[test]
fn help_lists_the_keys_of_the_screen_shown() {
    let mut ui = train_ui();
    let keys: Vec<&str> = ui.screen_keys().iter().map(|(k, _)| *k).collect();
    assert!(keys.contains(&"r") && keys.contains(&"n") && keys.contains(&"Enter"));
    on_key(&mut ui, k(KeyCode::Char('2')));
    let keys: Vec<&str> = ui.screen_keys().iter().map(|(k, _)| *k).collect();
    assert!(keys.contains(&"p") && !keys.contains(&"r"));
}

fn generalize_ui() -> UiState {
    let mut ui = peg_ui();
    on_key(&mut ui, k(KeyCode::Char('4')));
    assert_eq!(ui.tab, Tab::Generalize);
    ui
}

#[test]
fn g_issues_exactly_the_generalize_action_with_the_edited_run() {
    let mut ui = generalize_ui();
    // The defaults are the paper's run.
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('g'))),
        [UiCommand::Apply(Action::generalize(
            10,
            20,
            "attention".into()
        ))]
    );
    // train: Right twice, Shift+Left once (10 steps): 10 -> 12 -> 2. The run's own rows
    // change the editor only; no action until `g`.
    on_key(&mut ui, k(KeyCode::Down));
    assert!(on_key(&mut ui, k(KeyCode::Right)).is_empty());
    assert!(on_key(&mut ui, k(KeyCode::Char('l'))).is_empty());
    assert!(on_key(&mut ui, KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT)).is_empty());
    assert_eq!(ui.generalize.setup.train, 2);
    // test: typed.
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(ui.mode, Mode::EditSetup);
    assert_eq!(ui.prompt.input.value(), "20");
    on_key(&mut ui, k(KeyCode::Backspace));
    on_key(&mut ui, k(KeyCode::Backspace));
    assert!(typed(&mut ui, "5").is_empty());
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert_eq!((ui.mode, ui.generalize.setup.test), (Mode::Normal, 5));
    // policy cycles attention -> mlp -> both.
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Right));
    on_key(&mut ui, k(KeyCode::Right));
    assert_eq!(ui.generalize.setup.policy, "both");
    // Nothing was issued along the way; `g` issues exactly the edited run, once.
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('g'))),
        [UiCommand::Apply(Action::generalize(2, 5, "both".into()))]
    );
    // x cancels it.
    ui.job_running = true;
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Char('x'))),
        [UiCommand::CancelJob]
    );
    // `g` on another screen is nothing.
    on_key(&mut ui, k(KeyCode::Char('3')));
    assert!(on_key(&mut ui, k(KeyCode::Char('g'))).is_empty());
}

#[test]
fn the_generalize_editor_validates_ranges_and_issues_workbench_actions() {
    let mut ui = generalize_ui();
    // train is 1..=1000: Left from 1 stays and says so; a typed 0 is the range error, the
    // prompt stays open, Esc leaves the value.
    on_key(&mut ui, k(KeyCode::Down));
    ui.generalize.setup.train = 1;
    assert!(on_key(&mut ui, k(KeyCode::Left)).is_empty());
    assert_eq!(ui.generalize.setup.train, 1);
    assert!(
        ui.messages
            .current
            .as_ref()
            .is_some_and(|m| m.text.contains("bottom") && m.text.contains("1..=1000"))
    );
    on_key(&mut ui, k(KeyCode::Enter));
    on_key(&mut ui, k(KeyCode::Backspace));
    typed(&mut ui, "0");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    let m = ui.messages.current.clone().expect("an error");
    assert!(
        m.error && m.text.contains("train") && m.text.contains("1..=1000"),
        "{m:?}"
    );
    assert_eq!(ui.mode, Mode::EditSetup);
    on_key(&mut ui, k(KeyCode::Backspace));
    typed(&mut ui, "1001");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert!(ui.messages.current.as_ref().is_some_and(|m| m.error));
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!((ui.mode, ui.generalize.setup.train), (Mode::Normal, 1));
    // test is 0..=1000: 0 is a run without test placements.
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Enter));
    on_key(&mut ui, k(KeyCode::Backspace));
    on_key(&mut ui, k(KeyCode::Backspace));
    typed(&mut ui, "0");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert_eq!(ui.generalize.setup.test, 0);
    // policy takes its three names only.
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Enter));
    for _ in 0.."attention".len() {
        on_key(&mut ui, k(KeyCode::Backspace));
    }
    typed(&mut ui, "cnn");
    assert!(on_key(&mut ui, k(KeyCode::Enter)).is_empty());
    assert!(
        ui.messages
            .current
            .as_ref()
            .is_some_and(|m| m.error && m.text.contains("attention|mlp|both"))
    );
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.generalize.setup.policy, "attention");
    // The seed and the iterations are the workbench's: a change is a `set` (recorded).
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Right)),
        [set("seed", ParamValue::Integer(1))]
    );
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("max_iterations", ParamValue::Integer(19))]
    );
    // Where the auxiliary references end is the workbench's too (moved by default; a step
    // left is the previous name).
    on_key(&mut ui, k(KeyCode::Down));
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("pretrain_goals", ParamValue::Choice("task".into()))]
    );
    // So are the DAgger rounds (2 by default; a step left is 1).
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Left)),
        [set("dagger", ParamValue::Integer(1))]
    );
    // The task is the workbench's too: a step loads the next built-in task, a typed path
    // loads that file.
    on_key(&mut ui, k(KeyCode::Home));
    ui.generalize.setup.task = "peg".into();
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Right)),
        [UiCommand::Apply(Action::LoadTask {
            task: "gear".into()
        })]
    );
    on_key(&mut ui, k(KeyCode::Enter));
    for _ in 0..4 {
        on_key(&mut ui, k(KeyCode::Backspace));
    }
    typed(&mut ui, "./mine/task.toml");
    assert_eq!(
        on_key(&mut ui, k(KeyCode::Enter)),
        [UiCommand::Apply(Action::LoadTask {
            task: "./mine/task.toml".into()
        })]
    );
    // The help and the status line name the keys.
    let keys: Vec<&str> = ui.screen_keys().iter().map(|(k, _)| *k).collect();
    assert!(keys.contains(&"g") && keys.contains(&"Enter"));
    assert!(ui.status_keys().contains("g generalize"));
}

#[test]
fn help_opens_at_a_command_or_parameter_and_scrolls() {
    let mut ui = peg_ui();
    typed(&mut ui, ":help set");
    assert!(
        on_key(&mut ui, k(KeyCode::Enter)).is_empty(),
        "the TUI's own"
    );
    assert_eq!(ui.mode, Mode::Help);
    let lines = ui.help_lines();
    assert!(
        matches!(&lines[ui.messages.overlay_scroll], fitbench::tui::HelpLine::Entry(k, _) if k.starts_with(":set ")),
        "{:?}",
        lines[ui.messages.overlay_scroll]
    );
    // A parameter has its line too, with its unit, range and default.
    on_key(&mut ui, k(KeyCode::Esc));
    typed(&mut ui, ":help kp");
    on_key(&mut ui, k(KeyCode::Enter));
    let fitbench::tui::HelpLine::Entry(key, doc) = &ui.help_lines()[ui.messages.overlay_scroll]
    else {
        panic!("an entry");
    };
    assert_eq!(key, "kp");
    assert!(doc.contains("1/s^2") && doc.contains("default 50"), "{doc}");
    // The arrows and page keys scroll within the lines; any other key closes.
    let at = ui.messages.overlay_scroll;
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(ui.messages.overlay_scroll, at + 1);
    on_key(&mut ui, k(KeyCode::PageUp));
    assert_eq!(ui.messages.overlay_scroll, at + 1 - 10);
    on_key(&mut ui, k(KeyCode::End));
    assert_eq!(ui.messages.overlay_scroll, lines.len() - 1);
    on_key(&mut ui, k(KeyCode::Down));
    assert_eq!(
        ui.messages.overlay_scroll,
        lines.len() - 1,
        "not past the end"
    );
    assert_eq!(ui.mode, Mode::Help);
    on_key(&mut ui, k(KeyCode::Char('z')));
    assert_eq!(ui.mode, Mode::Normal);
    // An unknown word is an error, and the help stays closed.
    typed(&mut ui, ":help frobnicate");
    on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(ui.mode, Mode::Normal);
    assert!(ui.messages.current.as_ref().unwrap().error);
}

#[test]
fn the_message_log_keeps_every_message_and_opens_at_the_newest() {
    let mut ui = peg_ui();
    ui.info("first");
    ui.error("second, an error");
    ui.info("third");
    assert_eq!(ui.messages.log.len(), 3);
    assert!(ui.messages.log[1].error);
    on_key(&mut ui, k(KeyCode::Char('m')));
    assert_eq!(ui.mode, Mode::Messages);
    assert_eq!(ui.messages.overlay_scroll, 2, "at the newest");
    on_key(&mut ui, k(KeyCode::Home));
    assert_eq!(ui.messages.overlay_scroll, 0);
    on_key(&mut ui, k(KeyCode::Esc));
    assert_eq!(ui.mode, Mode::Normal);
    typed(&mut ui, ":messages");
    on_key(&mut ui, k(KeyCode::Enter));
    assert_eq!(ui.mode, Mode::Messages);
    // The log keeps the newest LOG_CAP.
    for i in 0..fitbench::tui::LOG_CAP {
        ui.info(format!("m{i}"));
    }
    assert_eq!(ui.messages.log.len(), fitbench::tui::LOG_CAP);
    assert_eq!(ui.messages.log[0].text, "m0");
}
