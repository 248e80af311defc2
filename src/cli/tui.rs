//! `fitbench tui [TASK] [--replay ID]` and the no-argument default: the terminal loop around
//! [`fitbench::tui::App`]. The terminal is restored on exit, on error and on panic
//! (`ratatui::try_init` installs a panic hook that restores it before the message is printed).

use std::time::Duration;

use fitbench::tui::{App, on_key, render};
use fitbench::workbench::Action;
use ratatui::crossterm::event::{self, Event, KeyEventKind};

use super::session::store;
use crate::{Cli, Exit};

/// Frame period while idle (s): keys are read as they come, jobs polled at this rate.
const FRAME: Duration = Duration::from_millis(33);

/// Open the workbench on `task` (a built-in name or a path), or read-only on session `replay`.
pub fn tui(cli: &Cli, task: Option<&str>, replay: Option<&str>) -> Result<(), Exit> {
    use std::io::IsTerminal;
    if !std::io::stdout().is_terminal() || !std::io::stdin().is_terminal() {
        return Err(Exit::bad_input(
            "the workbench needs a terminal; for scripts use `fitbench run SCRIPT`, and `fitbench tasks` lists the tasks",
        ));
    }
    let store = store(cli)?;
    let mut app = match replay {
        Some(id) => App::replay_only(store, id).map_err(Exit::bad_input)?,
        None => {
            let mut app = App::new(store, 0, "tui").map_err(Exit::bad_input)?;
            app.submit(Action::LoadTask {
                task: task.unwrap_or("peg").to_string(),
            });
            app
        }
    };
    let mut terminal = ratatui::try_init().map_err(|e| Exit::failed(format!("terminal: {e}")))?;
    let result = run(&mut terminal, &mut app);
    ratatui::restore();
    let id = app.close().map_err(Exit::bad_input)?;
    result?;
    if let Some(id) = id {
        println!("session {id} recorded");
    }
    Ok(())
}

fn run(terminal: &mut ratatui::DefaultTerminal, app: &mut App) -> Result<(), Exit> {
    let io = |e: std::io::Error| Exit::failed(format!("terminal: {e}"));
    while !app.should_quit() {
        app.poll();
        terminal
            .draw(|f| render(f, f.area(), &app.view()))
            .map_err(io)?;
        if event::poll(FRAME).map_err(io)? {
            // Take every waiting event before drawing again, so typing never lags frames.
            loop {
                match event::read().map_err(io)? {
                    Event::Key(k) if k.kind != KeyEventKind::Release => {
                        let cmds = on_key(&mut app.ui, k);
                        app.handle(cmds);
                    }
                    _ => {} // a resize is picked up by the next draw
                }
                if app.should_quit() || !event::poll(Duration::ZERO).map_err(io)? {
                    break;
                }
            }
        }
    }
    Ok(())
}
