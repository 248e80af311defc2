//! The application behind the TUI: it owns the [`Workbench`], runs every action as a job
//! (one at a time, in the order asked), records each finished one through the session store
//! exactly as `fitbench run` does ([`SessionWriter::record`]), measures a task's models (the
//! workbench loads them with the task) once per content hash on a worker thread, and verifies
//! stored sessions as jobs. Nothing here blocks on a job or touches the terminal:
//! [`App::poll`] takes what is ready, every frame.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::sync::mpsc;
use std::time::Instant;

use super::data::{GeneralizeData, PlanData, TaskInfo, TrainData};
use super::state::{Mode, UiCommand, UiState};
use super::view3d::Camera;
use super::views::{Header, ViewState};
use crate::session::{RecordedSession, SessionError, SessionSummary, SessionWriter, Store};
use crate::workbench::{
    Action, JobEvent, JobHandle, Outcome, Progress, TaskState, TrainCurves, TrainSnapshot,
    Workbench, WorkbenchError,
};

/// A workbench action running as a job.
struct Running {
    handle: JobHandle,
    started: Instant,
    progress: Option<Progress>,
    /// When the phase of the latest progress began (for the estimate of what is left).
    phase_started: Instant,
}

/// A `replay --verify` running on a worker thread.
struct Verifying {
    id: String,
    rx: mpsc::Receiver<VerifyEvent>,
    done: usize,
    total: usize,
    cancel: Arc<std::sync::atomic::AtomicBool>,
}

enum VerifyEvent {
    Step(usize),
    Done(Result<crate::session::replay::VerifyReport, String>),
}

/// Models being loaded for a task content hash.
struct Loading {
    hash: String,
    rx: mpsc::Receiver<Result<TaskInfo, String>>,
}

/// A stored session opened for stepping through its recorded outcomes.
#[derive(Debug, Clone)]
pub struct ReplayView {
    /// The session id.
    pub id: String,
    /// Its task, if any.
    pub task: Option<String>,
    /// What opened it and when.
    pub front: String,
    /// When it started.
    pub started: String,
    /// Whether it has no end record.
    pub interrupted: bool,
    /// Each action as a command with its recorded outcome or error message.
    pub steps: Vec<(String, Result<Outcome, String>)>,
    /// What each step's outcome plots, from the recorded outcomes alone (one per step).
    pub plots: Vec<Option<ReplayPlot>>,
}

/// What a recorded outcome plots in an opened session.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayPlot {
    /// A `train`, `ilqg` or `eval`: the training's iterations up to it and the latest
    /// iteration's curves, as the Train screen draws them.
    Train(TrainData),
    /// A `generalize`: the placements and Table III, as the Generalize screen draws them.
    Generalize(GeneralizeData),
    /// A `plan`: its reference trajectory (read from the session's artifact), as the Plan
    /// screen draws it.
    Plan(PlanData),
}

/// The plots of recorded outcomes `steps`: a training's iterations are gathered back over
/// the `ilqg`s and `train`s of the session that make it up (each outcome says how many
/// iterations the training had in all), the control period and the success threshold come
/// from the latest `task` outcome before the step.
pub fn replay_plots(steps: &[(String, Result<Outcome, String>)]) -> Vec<Option<ReplayPlot>> {
    let outcome = |i: usize| steps[i].1.as_ref().ok();
    let task_figures = |i: usize| {
        (0..=i)
            .rev()
            .find_map(|j| match outcome(j) {
                Some(Outcome::TaskLoaded(t)) => Some((t.dt, t.success_mm)),
                _ => None,
            })
            .unwrap_or((0.05, 2.0))
    };
    // The training that step `i` ends: its iterations (oldest first) and its latest curves.
    let training = |i: usize| -> Option<(String, Vec<crate::gps::TrainIteration>, TrainCurves)> {
        let (method, total, curves) = (0..=i).rev().find_map(|j| match outcome(j) {
            Some(Outcome::Trained(t)) => Some((
                t.method.clone(),
                t.total_iterations as usize,
                t.curves.clone().unwrap_or_default(),
            )),
            // A plan starts the training afresh.
            Some(Outcome::Planned(_)) | Some(Outcome::TaskLoaded(_)) => {
                Some((String::new(), 0, TrainCurves::default()))
            }
            _ => None,
        })?;
        if total == 0 {
            return None;
        }
        let mut parts = Vec::new();
        let mut have = 0;
        for j in (0..=i).rev() {
            if let Some(Outcome::Trained(t)) = outcome(j) {
                parts.push(&t.iterations);
                have += t.iterations.len();
                if have >= total || t.total_iterations as usize == t.iterations.len() {
                    break;
                }
            }
        }
        let mut rows: Vec<_> = parts.into_iter().rev().flatten().cloned().collect();
        rows.drain(..rows.len().saturating_sub(total));
        Some((method, rows, curves))
    };
    (0..steps.len())
        .map(|i| match outcome(i)? {
            Outcome::Trained(t) if !t.iterations.is_empty() => {
                let (method, iterations, curves) = training(i)?;
                let (dt, success_mm) = task_figures(i);
                let mut d = TrainData::from_snapshot(
                    &TrainSnapshot { iterations, curves },
                    &method,
                    dt,
                    success_mm,
                    false,
                );
                let k = &t.kept;
                d.repeats = (k.repeats > 0).then_some((k.repeat_successes, k.repeats));
                d.polish = k.polish.clone();
                Some(ReplayPlot::Train(d))
            }
            Outcome::Evaluated(e) => {
                let (_, iterations, _) = training(i).unwrap_or_default();
                let (dt, success_mm) = task_figures(i);
                Some(ReplayPlot::Train(TrainData::from_snapshot(
                    &TrainSnapshot {
                        iterations,
                        curves: TrainCurves {
                            eval_distance_mm: e.distance_mm.clone(),
                            ..TrainCurves::default()
                        },
                    },
                    &e.method,
                    dt,
                    success_mm,
                    false,
                )))
            }
            Outcome::Generalized(r) => Some(ReplayPlot::Generalize(GeneralizeData::from_report(r))),
            _ => None,
        })
        .collect()
}

impl ReplayView {
    /// The recorded outcomes of `s`, read without recomputing anything.
    pub fn from_recorded(s: &RecordedSession) -> Result<ReplayView, SessionError> {
        let outcomes = s.outcomes()?;
        let steps: Vec<_> = s
            .records
            .iter()
            .map(|r| r.command.clone())
            .zip(outcomes)
            .collect();
        let mut plots = replay_plots(&steps);
        for (plot, (_, res)) in plots.iter_mut().zip(&steps) {
            if let Ok(Outcome::Planned(p)) = res {
                // The reference the plan wrote; an artifact that is missing or unreadable
                // leaves the step with its numbers only.
                let path = s.dir.join("artifacts").join(&p.artifact);
                *plot = std::fs::read(path)
                    .ok()
                    .and_then(|b| serde_json::from_slice::<crate::plan::Reference>(&b).ok())
                    .map(|r| ReplayPlot::Plan(PlanData::from_reference(&r)));
            }
        }
        Ok(ReplayView {
            id: s.id.clone(),
            task: s.manifest.task.clone(),
            front: s.manifest.front.clone(),
            started: s.manifest.started.clone(),
            interrupted: s.interrupted(),
            plots,
            steps,
        })
    }
}

/// The TUI's application state; see the module documentation.
pub struct App {
    wb: Workbench,
    writer: Option<SessionWriter>,
    store: Option<Store>,
    /// The UI state the key handler works on.
    pub ui: UiState,
    queue: VecDeque<Action>,
    job: Option<Running>,
    verify: Option<Verifying>,
    loading: Option<Loading>,
    scenes: HashMap<String, Arc<TaskInfo>>,
    scene_error: Option<String>,
    /// The content hash whose models failed to load (not tried again).
    scene_failed: Option<String>,
    sessions: Vec<SessionSummary>,
    replay: Option<ReplayView>,
    plan: Option<PlanData>,
    plan_src: Option<Arc<crate::plan::Plan>>,
    train: Option<TrainData>,
    train_src: Option<Arc<crate::gps::Trainer>>,
    /// The training as the running job reported it last (drawn instead of `train`).
    train_live: Option<TrainData>,
    /// The latest `eval` outcome's distances, for the Train view when no trainer has one
    /// (an `eval` before any training evaluates a controller it does not keep).
    eval: Option<(String, Vec<f64>)>,
    /// The Train view's data must be rebuilt (a new `eval`, a new plan).
    train_dirty: bool,
    /// The latest `generalize` outcome, as the Generalize screen draws it.
    generalize: Option<GeneralizeData>,
    last: Option<String>,
    quit: bool,
}

impl App {
    /// A working session recorded in `store` (a new session opened by `front`), on a fresh
    /// workbench with seed `seed`.
    pub fn new(store: Store, seed: u64, front: &str) -> Result<App, SessionError> {
        let wb = Workbench::new(seed);
        let writer = store.create(wb.params().seed, front)?;
        let mut app = App::blank(wb, Some(writer), Some(store));
        app.refresh_sessions();
        Ok(app)
    }

    /// A read-only view of stored session `id` (`fitbench tui --replay ID`): no actions run
    /// and nothing is recorded.
    pub fn replay_only(store: Store, id: &str) -> Result<App, SessionError> {
        let s = store.read(id)?;
        let mut app = App::blank(Workbench::new(s.manifest.seed), None, Some(store));
        app.ui.read_only = true;
        app.refresh_sessions();
        app.ui.sessions.sel = app.sessions.iter().position(|x| x.id == s.id).unwrap_or(0);
        app.open(&s)?;
        app.ui.tab = super::state::Tab::Sessions;
        Ok(app)
    }

    fn blank(wb: Workbench, writer: Option<SessionWriter>, store: Option<Store>) -> App {
        App {
            wb,
            writer,
            store,
            ui: UiState::default(),
            queue: VecDeque::new(),
            job: None,
            verify: None,
            loading: None,
            scenes: HashMap::new(),
            scene_error: None,
            scene_failed: None,
            sessions: Vec::new(),
            replay: None,
            plan: None,
            plan_src: None,
            train: None,
            train_src: None,
            train_live: None,
            eval: None,
            train_dirty: false,
            generalize: None,
            last: None,
            quit: false,
        }
    }

    /// The workbench.
    pub fn workbench(&self) -> &Workbench {
        &self.wb
    }

    /// The id of the session being recorded (None when read-only).
    pub fn session_id(&self) -> Option<&str> {
        self.writer.as_ref().map(|w| w.id())
    }

    /// True once the user asked to quit.
    pub fn should_quit(&self) -> bool {
        self.quit
    }

    /// True while a job, a verification or a model load runs, or actions wait.
    pub fn busy(&self) -> bool {
        self.job.is_some()
            || self.verify.is_some()
            || self.loading.is_some()
            || !self.queue.is_empty()
    }

    /// The scene of the loaded task (in a read-only replay, of the task the step shown had
    /// loaded), once its models are loaded.
    pub fn scene(&self) -> Option<&Arc<TaskInfo>> {
        let hash = match self.replayed_task() {
            Some((_, hash)) => hash,
            None => &self.wb.state().task.as_ref()?.content_hash,
        };
        self.scenes.get(hash)
    }

    /// In a read-only replay, the task the step shown had loaded: the `task` command's
    /// argument and the content hash the session recorded for it.
    fn replayed_task(&self) -> Option<(&str, &str)> {
        let r = self.replay.as_ref().filter(|_| self.ui.read_only)?;
        let upto = (self.ui.sessions.replay_pos + 1).min(r.steps.len());
        r.steps[..upto]
            .iter()
            .rev()
            .find_map(|(command, result)| match result {
                Ok(Outcome::TaskLoaded(t)) => {
                    Some((command.strip_prefix("task ")?, t.content_hash.as_str()))
                }
                _ => None,
            })
    }

    /// Queue an action; it runs as a job after the ones before it.
    pub fn submit(&mut self, action: Action) {
        if self.ui.read_only {
            self.ui.error(format!(
                "`{action}`: this is a read-only replay; nothing can change"
            ));
            return;
        }
        self.queue.push_back(action);
        self.pump();
    }

    /// Do what the key handler asked.
    pub fn handle(&mut self, cmds: Vec<UiCommand>) {
        for c in cmds {
            match c {
                UiCommand::Apply(a) => self.submit(a),
                UiCommand::CancelJob => self.cancel(),
                UiCommand::Quit => {
                    self.queue.clear();
                    self.cancel();
                    self.quit = true;
                }
                UiCommand::RefreshSessions => self.refresh_sessions(),
                UiCommand::ShowQueue => self.show_queue(),
                UiCommand::ClearQueue => {
                    let n = self.queue.len();
                    self.queue.clear();
                    self.ui.info(match n {
                        0 => "nothing was queued".to_string(),
                        n => format!("dropped the {n} queued action(s); the running job goes on"),
                    });
                }
                UiCommand::OpenSession(i) => self.open_index(i),
                UiCommand::VerifySession(i) => self.verify_index(i),
            }
        }
        self.sync_ui();
    }

    /// Say what waits behind the running job, in order.
    fn show_queue(&mut self) {
        let list: Vec<String> = self.queue.iter().map(|a| format!("`{a}`")).collect();
        let msg = match (&self.job, list.is_empty()) {
            (_, true) => "nothing queued: an action starts as soon as it is entered".to_string(),
            (Some(j), false) => format!(
                "queued behind `{}`, to run in turn: {} (`:queue clear` drops them)",
                j.handle.action(),
                list.join(", ")
            ),
            (None, false) => format!("queued: {}", list.join(", ")),
        };
        self.ui.info(msg);
    }

    fn cancel(&mut self) {
        if let Some(j) = &self.job {
            j.handle.cancel();
            self.ui.info(format!("cancelling `{}`", j.handle.action()));
        } else if let Some(v) = &self.verify {
            v.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            self.ui.info(format!(
                "cancelling the verification of {} (after the action it is replaying)",
                v.id
            ));
        } else {
            self.ui.info("no job is running");
        }
    }

    fn pump(&mut self) {
        if self.job.is_none()
            && let Some(a) = self.queue.pop_front()
        {
            self.job = Some(Running {
                handle: self.wb.spawn(a),
                started: Instant::now(),
                progress: None,
                phase_started: Instant::now(),
            });
        }
        self.sync_ui();
    }

    /// Take whatever finished or progressed since the last call (never blocks).
    pub fn poll(&mut self) {
        let mut finished = None;
        let mut live = None;
        if let Some(j) = &mut self.job {
            while let Some(ev) = j.handle.try_next() {
                match ev {
                    JobEvent::Progress(mut p) => {
                        if let Some(m) = p.map.take() {
                            self.generalize = Some(GeneralizeData::from_map(&m));
                        }
                        if let Some(snap) = p.train.take() {
                            let method = match j.handle.action() {
                                Action::Train {
                                    method: Some(m), ..
                                } => *m,
                                _ => self.wb.params().method,
                            };
                            live = Some((snap, method));
                        }
                        if j.progress.as_ref().is_none_or(|q| q.phase != p.phase) {
                            j.phase_started = Instant::now();
                        }
                        j.progress = Some(p);
                    }
                    JobEvent::Finished(f) => {
                        finished = Some((f, j.started.elapsed().as_secs_f64()));
                        break;
                    }
                }
            }
        }
        if let Some((snap, method)) = live {
            self.train_live = Some(self.train_data(&snap, method.name(), true));
        }
        if let Some((f, wall)) = finished {
            self.job = None;
            self.train_live = None;
            let action = f.action().clone();
            let result = self.wb.finish(*f);
            self.record(&action, &result, wall);
            self.after(&action, &result);
            self.pump();
        }
        self.ensure_replayed_scene();
        self.poll_loading();
        self.poll_verify();
        self.sync_ui();
    }

    /// Poll until nothing runs and nothing waits (for tests and benches; the TUI never calls it).
    pub fn wait_idle(&mut self) {
        while self.busy() {
            self.poll();
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// Record a finished action in the session, as `fitbench run` does. A job cancelled with
    /// nothing kept (`Cancelled`) changed nothing and is not recorded; one that kept its
    /// finished iterations comes as an action cancelled at its stop point, and is.
    fn record(&mut self, action: &Action, result: &Result<Outcome, WorkbenchError>, wall: f64) {
        if matches!(result, Err(WorkbenchError::Cancelled { .. })) {
            return;
        }
        if let Some(w) = &mut self.writer
            && let Err(e) = w.record(&mut self.wb, None, action, result, wall)
        {
            self.ui
                .error(format!("the session could not be recorded: {e}"));
        }
    }

    fn after(&mut self, action: &Action, result: &Result<Outcome, WorkbenchError>) {
        match result {
            Ok(o) => {
                let s = o.summary();
                if o.is_failed_assertion() {
                    self.ui.error(format!("assertion {s}"));
                } else {
                    self.ui.info(s.clone());
                }
                self.last = Some(s);
                if matches!(o, Outcome::TaskLoaded(_)) {
                    self.ensure_scene();
                }
                if let Outcome::Evaluated(e) = o {
                    self.eval = Some((e.method.clone(), e.distance_mm.clone()));
                    self.train_dirty = true;
                }
                if let Outcome::Generalized(r) = o {
                    self.generalize = Some(GeneralizeData::from_report(r));
                }
            }
            Err(e @ WorkbenchError::Cancelled { .. }) => {
                self.ui.info(format!("{e} (not recorded in the session)"))
            }
            Err(e) => self.ui.error(naming_the_action_once(action, e)),
        }
    }

    /// Start loading the models of the current task unless they are cached or loading.
    fn ensure_scene(&mut self) {
        let Some(ts) = self.wb.state().task.clone() else {
            return;
        };
        if self.scenes.contains_key(&ts.content_hash)
            || self
                .loading
                .as_ref()
                .is_some_and(|l| l.hash == ts.content_hash)
        {
            self.reset_camera();
            return;
        }
        let hash = ts.content_hash.clone();
        self.start_loading(hash, move || load_scene(&ts));
    }

    /// Load the scene of content hash `hash` with `load` on a thread of its own; `poll` picks
    /// it up.
    fn start_loading(
        &mut self,
        hash: String,
        load: impl FnOnce() -> Result<TaskInfo, String> + Send + 'static,
    ) {
        let (tx, rx) = mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("fitbench-assets".into())
            .spawn(move || {
                let _ = tx.send(load());
            });
        match spawned {
            Ok(_) => {
                self.scene_error = None;
                self.loading = Some(Loading { hash, rx });
            }
            Err(e) => self.scene_error = Some(format!("cannot start a loader thread: {e}")),
        }
    }

    /// In a read-only replay, the recorded plots at or before the step shown, newest first,
    /// so the Plan and Train screens draw what the session had by then.
    fn replayed(&self) -> impl Iterator<Item = &ReplayPlot> {
        let r = self.replay.as_ref().filter(|_| self.ui.read_only);
        let plots = r.map_or(&[][..], |r| {
            &r.plots[..(self.ui.sessions.replay_pos + 1).min(r.plots.len())]
        });
        plots.iter().rev().flatten()
    }

    /// The recorded plan of [`App::replayed`].
    fn replayed_plan(&self) -> Option<&PlanData> {
        self.replayed().find_map(|p| match p {
            ReplayPlot::Plan(d) => Some(d),
            _ => None,
        })
    }

    /// The recorded training of [`App::replayed`] since its latest plan (a plan starts the
    /// training afresh).
    fn replayed_training(&self) -> Option<&TrainData> {
        self.replayed()
            .find_map(|p| match p {
                ReplayPlot::Train(d) => Some(Some(d)),
                ReplayPlot::Plan(_) => Some(None),
                ReplayPlot::Generalize(_) => None,
            })
            .flatten()
    }

    /// In a read-only replay, start loading the models of the task the step shown had loaded
    /// (read again from its file, so the parts are drawn) unless they are cached, loading, or
    /// failed to load before.
    fn ensure_replayed_scene(&mut self) {
        let Some((task, hash)) = self
            .replayed_task()
            .map(|(t, h)| (t.to_string(), h.to_string()))
        else {
            return;
        };
        if self.scenes.contains_key(&hash)
            || self.loading.is_some()
            || self.scene_failed.as_deref() == Some(hash.as_str())
        {
            return;
        }
        let want = hash.clone();
        self.start_loading(hash, move || load_recorded_scene(&task, &want));
    }

    /// Look at the scene's centre from the default direction, fitted; `0` comes back here.
    fn reset_camera(&mut self) {
        if let Some(s) = self.scene() {
            self.ui.view3d.home = Camera::looking_at(s.centre());
            self.ui.view3d.camera = self.ui.view3d.home;
        }
    }

    fn poll_loading(&mut self) {
        let Some(l) = &self.loading else { return };
        match l.rx.try_recv() {
            Ok(r) => {
                let hash = l.hash.clone();
                self.loading = None;
                match r {
                    Ok(info) => {
                        self.scenes.insert(hash, Arc::new(info));
                        self.reset_camera();
                    }
                    Err(e) => {
                        self.scene_error = Some(e);
                        self.scene_failed = Some(hash);
                    }
                }
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => {
                self.loading = None;
                self.scene_error = Some("the model loader stopped without a result".into());
            }
        }
    }

    /// Read the session listing again.
    pub fn refresh_sessions(&mut self) {
        let Some(store) = &self.store else { return };
        match store.list() {
            Ok(l) => {
                self.sessions = l.sessions;
                if let Some(w) = l.warnings.first() {
                    self.ui
                        .error(format!("{} unreadable session(s): {w}", l.warnings.len()));
                }
            }
            Err(e) => self.ui.error(e.to_string()),
        }
        self.ui.sessions.count = self.sessions.len();
        self.ui.sessions.sel = self
            .ui
            .sessions
            .sel
            .min(self.sessions.len().saturating_sub(1));
    }

    fn read_index(&mut self, i: usize) -> Option<RecordedSession> {
        let id = self.sessions.get(i)?.id.clone();
        let store = self.store.as_ref()?;
        match store.read(&id) {
            Ok(s) => Some(s),
            Err(e) => {
                self.ui.error(e.to_string());
                None
            }
        }
    }

    fn open(&mut self, s: &RecordedSession) -> Result<(), SessionError> {
        let r = ReplayView::from_recorded(s)?;
        self.ui.sessions.replay_len = r.steps.len();
        self.ui.sessions.replay_pos = 0;
        if r.steps.is_empty() {
            self.ui.info(format!("session {} has no actions", r.id));
        }
        self.replay = Some(r);
        Ok(())
    }

    fn open_index(&mut self, i: usize) {
        if let Some(s) = self.read_index(i)
            && let Err(e) = self.open(&s)
        {
            self.ui.error(e.to_string());
        }
    }

    fn verify_index(&mut self, i: usize) {
        if self.verify.is_some() {
            self.ui.error("a verification is already running");
            return;
        }
        let Some(s) = self.read_index(i) else { return };
        let (tx, rx) = mpsc::channel();
        let id = s.id.clone();
        let total = s.records.len();
        let cancel = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let token = Arc::clone(&cancel);
        let spawned = std::thread::Builder::new()
            .name("fitbench-verify".into())
            .spawn(move || {
                let step = tx.clone();
                let r = crate::session::replay::verify_until(&s, &token, &mut |i, _| {
                    let _ = step.send(VerifyEvent::Step(i));
                });
                let _ = tx.send(VerifyEvent::Done(Ok(r)));
            });
        match spawned {
            Ok(_) => {
                self.verify = Some(Verifying {
                    id,
                    rx,
                    done: 0,
                    total,
                    cancel,
                })
            }
            Err(e) => self.ui.error(format!("cannot start the verification: {e}")),
        }
    }

    fn poll_verify(&mut self) {
        let Some(v) = &mut self.verify else { return };
        let mut result = None;
        loop {
            match v.rx.try_recv() {
                Ok(VerifyEvent::Step(i)) => v.done = i + 1,
                Ok(VerifyEvent::Done(r)) => {
                    result = Some(r);
                    break;
                }
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    result = Some(Err(
                        "the verification thread stopped without a result".into()
                    ));
                    break;
                }
            }
        }
        let Some(r) = result else { return };
        let (id, v_total) = (v.id.clone(), v.total);
        self.verify = None;
        match r {
            Ok(rep) if rep.cancelled && rep.mismatches.is_empty() => self.ui.info(format!(
                "verification of {id} cancelled after {} of {} actions, every one identical so far",
                rep.actions, v_total
            )),
            Ok(rep) if rep.mismatches.is_empty() => self.ui.info(format!(
                "session {id} verified: {} actions replayed, 0 mismatches (every outcome identical)",
                rep.actions
            )),
            Ok(rep) => {
                let m = &rep.mismatches[0];
                self.ui.error(format!(
                    "session {id}: {} mismatch(es); first at action {} (`{}`), field {}: recorded {}, recomputed {}",
                    rep.mismatches.len(),
                    m.index,
                    m.command,
                    m.path,
                    m.recorded,
                    m.recomputed
                ))
            }
            Err(e) => self.ui.error(e),
        }
    }

    /// Bring the UI's mirrored fields up to date.
    fn sync_ui(&mut self) {
        let st = self.wb.state();
        self.ui.job_running = self.job.is_some() || self.verify.is_some() || !self.queue.is_empty();
        if !self.ui.job_running && self.ui.mode == Mode::ConfirmQuit {
            self.ui.mode = Mode::Normal;
        }
        self.ui.start = st.start.clone();
        match &st.task {
            Some(t) => {
                if self.ui.starts.len() != t.task.spec.starts.len()
                    || !t.task.spec.starts.keys().eq(self.ui.starts.iter())
                {
                    self.ui.starts = t.task.spec.starts.keys().cloned().collect();
                }
            }
            None => self.ui.starts.clear(),
        }
        if self.replay.is_some() && self.ui.sessions.replay_len == 0 {
            self.replay = None;
        }
        // The Plan view's data follows the workbench's latest plan.
        if !match (&st.plan, &self.plan_src) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        } {
            self.plan_src = st.plan.clone();
            self.plan = st
                .plan
                .as_ref()
                .map(|p| PlanData::from_reference(&p.reference));
            self.ui.plan.cursor = 0;
            // An `eval` belongs to the plan it ran on.
            self.eval = None;
            self.train_dirty = true;
        }
        self.ui.plan.len = self.plan.as_ref().map_or(0, |p| p.ee.len());
        // The Train view follows the workbench's training in progress.
        let same = match (&st.trainer, &self.train_src) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if !same || self.train_dirty {
            self.train_dirty = false;
            self.train_src = st.trainer.clone();
            self.train = match (&st.trainer, &self.eval) {
                (Some(t), eval) => {
                    let mut snap = TrainSnapshot::of(t);
                    if snap.curves.eval_distance_mm.is_empty()
                        && let Some((_, d)) = eval
                    {
                        snap.curves.eval_distance_mm = d.clone();
                    }
                    Some(self.train_data(&snap, t.method.name(), false))
                }
                (None, Some((method, d))) => Some(self.train_data(
                    &TrainSnapshot {
                        iterations: Vec::new(),
                        curves: TrainCurves {
                            eval_distance_mm: d.clone(),
                            ..TrainCurves::default()
                        },
                    },
                    method,
                    false,
                )),
                (None, None) => None,
            };
        }
        // The editors show the workbench's parameters and task with the waiting `set`s and
        // `task`s applied.
        let mut shown = st.params.clone();
        let mut task = st.task.as_ref().map(|t| t.task.spec.name.clone());
        for a in self
            .job
            .iter()
            .map(|j| j.handle.action())
            .chain(self.queue.iter())
        {
            match a {
                Action::SetParam { name, value } => {
                    let _ = shown.set(name, value);
                }
                Action::LoadTask { task: t } => task = Some(t.clone()),
                _ => {}
            }
        }
        if let Some(t) = task {
            self.ui.generalize.setup.task = t;
        }
        self.ui.generalize.setup.seed = shown.seed;
        self.ui.generalize.setup.max_iterations = shown.max_iterations;
        self.ui.generalize.setup.pretrain = shown.pretrain;
        self.ui.generalize.setup.pretrain_goals = shown.pretrain_goals.name().into();
        self.ui.generalize.setup.dagger = shown.dagger;
        self.ui.train.params = shown;
    }

    /// The Train view's data from a snapshot of a training of `method`.
    fn train_data(&self, snap: &TrainSnapshot, method: &str, live: bool) -> TrainData {
        let st = self.wb.state();
        let mut d = TrainData::from_snapshot(
            snap,
            method,
            st.task.as_ref().map_or(0.05, |ts| ts.task.spec.horizon.dt),
            st.task.as_ref().map_or(2.0, |ts| ts.task.spec.success_mm),
            live,
        );
        if !live && let Some(Outcome::Trained(t)) = &st.latest {
            let k = &t.kept;
            d.repeats = (k.repeats > 0).then_some((k.repeat_successes, k.repeats));
            d.polish = k.polish.clone();
        }
        d
    }

    /// What the views draw, borrowed from the application.
    pub fn view(&self) -> ViewState<'_> {
        let st = self.wb.state();
        let task: Option<&Arc<TaskState>> = st.task.as_ref();
        let job = if let Some(j) = &self.job {
            Some((j.handle.action().to_string(), j.progress.clone()))
        } else {
            self.verify.as_ref().map(|v| {
                (
                    format!("verify {}", v.id),
                    Some(Progress {
                        phase: "replay".into(),
                        done: v.done as u64,
                        total: v.total as u64,
                        message: String::new(),
                        train: None,
                        map: None,
                    }),
                )
            })
        };
        let elapsed_s = self.job.as_ref().map(|j| {
            (
                j.started.elapsed().as_secs_f64(),
                j.phase_started.elapsed().as_secs_f64(),
            )
        });
        ViewState {
            ui: &self.ui,
            header: Header {
                task: task
                    .map(|t| {
                        format!(
                            "{} ({})",
                            t.task.spec.name,
                            t.content_hash.get(..8).unwrap_or(&t.content_hash)
                        )
                    })
                    .or_else(|| {
                        // A read-only replay loads no task: the recorded one.
                        let r = self.replay.as_ref().filter(|_| self.ui.read_only)?;
                        Some(format!("{} (recorded)", r.task.as_deref()?))
                    }),
                start: st.start.clone(),
                session: self.session_id().map(str::to_string).or_else(|| {
                    self.replay
                        .as_ref()
                        .map(|r| format!("{} (read-only)", r.id))
                }),
                job,
                elapsed_s,
                queued: self.queue.len(),
            },
            params: &st.params,
            scene: self.scene().map(|s| &**s),
            scene_loading: self.loading.is_some(),
            scene_error: self.scene_error.as_deref(),
            plan: self.plan.as_ref().or_else(|| self.replayed_plan()),
            plan_stale: st.plan_stale(),
            train: self
                .train_live
                .as_ref()
                .or(self.train.as_ref())
                .or_else(|| self.replayed_training()),
            sessions: &self.sessions,
            replay: self.replay.as_ref(),
            live_session: self.writer.as_ref().map(|w| SessionSummary {
                id: w.id().to_string(),
                task: task.map(|t| t.task.spec.name.clone()),
                started: self
                    .sessions
                    .iter()
                    .find(|s| s.id == w.id())
                    .map_or_else(String::new, |s| s.started.clone()),
                actions: w.actions(),
                interrupted: false,
            }),
            last: self.last.as_deref(),
            generalize_setup: self.ui.generalize.setup.clone(),
            generalize: self.generalize.as_ref(),
            generalize_job: self.job.as_ref().and_then(|j| match j.handle.action() {
                Action::Generalize(_) => Some((j.handle.action().to_string(), j.progress.clone())),
                _ => None,
            }),
        }
    }

    /// End the session: cancel and drain a running job (recording it), and write the end
    /// record. Returns the session id (None when read-only).
    pub fn close(mut self) -> Result<Option<String>, SessionError> {
        self.queue.clear();
        if let Some(j) = self.job.take() {
            j.handle.cancel();
            let wall = j.started.elapsed().as_secs_f64();
            let f = j.handle.wait(&mut |_| {});
            let action = f.action().clone();
            let result = self.wb.finish(f);
            self.record(&action, &result, wall);
        }
        match self.writer.take() {
            Some(w) => {
                let id = w.id().to_string();
                w.finish()?;
                Ok(Some(id))
            }
            None => Ok(None),
        }
    }
}

/// An error's message, prefixed with the action unless the message names it already.
fn naming_the_action_once(action: &Action, e: &WorkbenchError) -> String {
    let (a, m) = (action.to_string(), e.to_string());
    if m.starts_with(&a) || m.contains(&format!("`{a}`")) {
        m
    } else {
        format!("`{a}`: {m}")
    }
}

/// Measure what the Task screen shows from the models the workbench loaded with the task.
fn load_scene(ts: &TaskState) -> Result<TaskInfo, String> {
    Ok(TaskInfo::from_task(&ts.task, &ts.assets, &ts.content_hash))
}

/// The scene of a replayed session's task `task` (a built-in name or a path), read from its
/// file again; refused when its content no longer hashes to `hash`, the recorded one.
fn load_recorded_scene(task: &str, hash: &str) -> Result<TaskInfo, String> {
    let cannot = |e: &dyn std::fmt::Display| format!("cannot draw the recorded task {task}: {e}");
    let loaded = crate::task::LoadedTask::load(task).map_err(|e| cannot(&e))?;
    let now = loaded.content_hash().map_err(|e| cannot(&e))?;
    if now != hash {
        return Err(format!(
            "cannot draw the recorded task {task}: its files changed since the session (content hash {} now, {} recorded)",
            now.get(..8).unwrap_or(&now),
            hash.get(..8).unwrap_or(hash)
        ));
    }
    let assets = crate::scene::load_assets(&loaded).map_err(|e| cannot(&e))?;
    Ok(TaskInfo::from_task(&loaded, &assets, hash))
}
