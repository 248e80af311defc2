//! The teachers: an iLQG controller trained at each training and auxiliary placement (the
//! warm start alone where it already inserts), the states their rollouts visit, and a shard's
//! teachers written and read again.

use super::*;

/// One teacher as a shard writes it: what cloning and relabelling need of it, not its iLQG
/// state (so a sharded run cannot take guided-policy-search rounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherRecord {
    /// Its unit ([`ShardPart::units`]).
    pub unit: u64,
    /// How it fared.
    pub outcome: TeacherOutcome,
    /// The states of its cloning rollouts, the noise-free one first (T rows of dX each).
    pub states: RolloutStates,
    /// Its final controller.
    pub controller: LinearGaussian,
}

/// The states of a teacher's rollouts: per rollout, T rows of dX.
pub type RolloutStates = Vec<Vec<Vec<f64>>>;

/// A teacher's outcome, its cloning rollouts' states and the trained controller.
pub(super) type Teacher = (TeacherOutcome, RolloutStates, Trainer);

/// How a teacher fared: its noise-free rollout, and its noisy cloning rollouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TeacherOutcome {
    /// Its noise-free rollout succeeded.
    pub success: bool,
    /// Of its noisy cloning rollouts, how many succeeded.
    pub rollouts: SplitCount,
    /// The iLQG iterations it took (0: the warm start alone, [`DataConfig::warm_teachers`]).
    #[serde(default)]
    pub iterations: u64,
}

/// A training error of placement `p`, named as the experiment reports it.
pub(super) fn placement_err(
    ctx: &TrialContext<'_>,
    p: &Placement,
    source: TrainError,
) -> ExperimentError {
    ExperimentError::Train {
        task: ctx.spec.name.clone(),
        start: format!("placement{}", p.trial),
        trial: p.trial,
        source: Box::new(source),
    }
}

/// The joint servo of placement `p` when the teachers ran on one (`gps.init.servo_omega`
/// above 0): its plan tracked on `cell`'s G, as [`crate::gps::Trainer::new`] builds it, so
/// that the network's actions are the corrections its teachers' were.
pub(super) fn placement_servo(
    ctx: &TrialContext<'_>,
    p: &Placement,
    cell: &crate::sim::Cell,
) -> Option<crate::control::JointServo> {
    let omega = ctx.gps.init.servo_omega;
    (omega > 0.0).then(|| {
        let ctx = &p.context(ctx);
        let g = crate::gps::warm_start_g(ctx.assets, ctx.spec, cell);
        let r = &p.plan.reference;
        crate::control::JointServo::on_inertia(r.q.clone(), r.dt, &g, omega)
    })
}

/// The simulated cell of placement `p` (its trial's estimation noise and geometry).
pub(super) fn placement_cell(
    ctx: &TrialContext<'_>,
    p: &Placement,
    sim_cfg: &SimConfig,
) -> Result<crate::sim::Cell, ExperimentError> {
    let ctx = &p.context(ctx);
    trial_cell(&p.setup(ctx), sim_cfg).map_err(|e| placement_err(ctx, p, e))
}

/// iLQG from one placement and its cloning data (one noise-free and `data.rollouts` noisy
/// rollouts of the final controller, labelled with its mean actions). Returns the teacher's
/// success too.
pub(super) fn teacher_data(
    ctx: &TrialContext<'_>,
    p: &Placement,
    data: &DataConfig,
    cancel: &AtomicBool,
) -> Result<Teacher, ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let ctx = &p.context(ctx);
    let mut trainer = Trainer::new(&p.setup(ctx), Method::MpIlqg, ctx.gps.clone()).map_err(err)?;
    if data.warm_teachers {
        // A warm start that succeeds ends training before its first iteration.
        trainer.last_eval = Some(trainer.evaluate().map_err(err)?);
    }
    train_until_success(&mut trainer, ctx.max_iterations, &mut |_, _| {
        !cancel.load(Ordering::Relaxed)
    })
    .map_err(err)?;
    if cancel.load(Ordering::Relaxed) {
        return Err(ExperimentError::Cancelled);
    }
    let (mut outcome, mut states) = teacher_states(ctx, p, &trainer, &[1 << 40], data)?;
    if outcome.success && data.polish_iterations > 0 {
        // Polish (DataConfig::polish_iterations): go on iterating, keep the controller
        // whose noisy rollouts succeed most.
        let mut best = trainer.clone();
        for _ in 0..data.polish_iterations {
            if outcome.rollouts.successes == outcome.rollouts.total
                || cancel.load(Ordering::Relaxed)
            {
                break;
            }
            match trainer.iterate() {
                Ok(row) if row.success => {
                    let (o, st) = teacher_states(ctx, p, &trainer, &[1 << 40], data)?;
                    if o.rollouts.successes > outcome.rollouts.successes {
                        (outcome, states, best) = (o, st, trainer.clone());
                    }
                }
                Ok(_) => {}
                Err(TrainError::Gps(
                    crate::gps::GpsError::EtaDiverged { .. }
                    | crate::gps::GpsError::FitSingular { .. },
                )) => break,
                Err(e) => return Err(err(e)),
            }
        }
        trainer = best;
    }
    if cancel.load(Ordering::Relaxed) {
        return Err(ExperimentError::Cancelled);
    }
    Ok((outcome, states, trainer))
}

/// The cloning data of `trainer`'s current controller from placement `p`: the states of its
/// noise-free rollout and of `data.rollouts` noisy ones, their noise scaled by
/// `data.noise_scale` (noise paths `[trial, path.., s]`,
/// disjoint from the training iterations' `[trial, it, s]`, it < 2^32), and its success.
pub(super) fn teacher_states(
    ctx: &TrialContext<'_>,
    p: &Placement,
    trainer: &Trainer,
    path: &[u64],
    data: &DataConfig,
) -> Result<(TeacherOutcome, RolloutStates), ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let eval = match trainer.last_eval.clone() {
        Some(e) => e,
        None => trainer.evaluate().map_err(err)?,
    };
    let t = eval.t;
    let du = eval.du;
    let noises: Vec<Noise> = (0..data.rollouts as u64)
        .map(|s| {
            let mut at = vec![p.trial];
            at.extend_from_slice(path);
            at.push(s);
            let mut n = Noise::draw(&p.tree, &at, t, du, 2.0);
            n.data.iter_mut().for_each(|v| *v *= data.noise_scale);
            n
        })
        .collect();
    let noisy = rollouts(trainer.cell(), trainer.controller(), &noises, t)
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
    let states = std::iter::once(&eval)
        .chain(noisy.iter())
        .map(|r| (0..r.t).map(|s| r.x_row(s).to_vec()).collect())
        .collect();
    let outcome = TeacherOutcome {
        iterations: trainer.iterations.len() as u64,
        success: eval.success,
        rollouts: SplitCount {
            successes: noisy.iter().filter(|r| r.success).count() as u64,
            total: noisy.len() as u64,
        },
    };
    Ok((outcome, states))
}

/// Relative step of the central differences of [`linearise`]: `h_j = LINEARISE_STEP (1 +
/// |x_j|)`.
pub const LINEARISE_STEP: f64 = 1e-5;

/// `policy` linearised along `states` (one state of dX per step; T = `like.t`): at step t,
/// `K_t = d pi_t / dx` at `x_t` by central differences and `k_t = pi_t(x_t) - K_t x_t`, so the
/// linear controller reproduces the policy's action at `x_t` and its first-order change
/// around it. The covariances are `like`'s (the teacher's), so the penalty built from it
/// measures how far the teacher's and the network's mean actions differ in the teacher's
/// own exploration metric (the network term of a guided-policy-search step,
/// [`crate::gps::QuadCost::add_policy_penalty`]).
pub fn linearise(
    policy: &dyn Policy,
    states: &[Vec<f64>],
    like: &LinearGaussian,
) -> Result<LinearGaussian, ExperimentError> {
    let (t, dx, du) = (like.t, like.dx, like.du);
    if states.len() != t || states.iter().any(|x| x.len() != dx) {
        return Err(ExperimentError::BadInput(format!(
            "linearise: {} states of {:?} numbers for a controller of T = {t}, dX = {dx}",
            states.len(),
            states.first().map(|x| x.len())
        )));
    }
    let zeros = vec![0.0; du];
    let (mut up, mut um) = (vec![0.0; du], vec![0.0; du]);
    let mut out = like.clone();
    for (step, x0) in states.iter().enumerate() {
        let mut x = x0.clone();
        let k = &mut out.k_mat[step];
        for j in 0..dx {
            let h = LINEARISE_STEP * (1.0 + x0[j].abs());
            x[j] = x0[j] + h;
            policy.act(step, &x, &zeros, &mut up);
            x[j] = x0[j] - h;
            policy.act(step, &x, &zeros, &mut um);
            x[j] = x0[j];
            for i in 0..du {
                k[(i, j)] = (up[i] - um[i]) / (2.0 * h);
            }
        }
        policy.act(step, x0, &zeros, &mut up);
        let kv = &mut out.k_vec[step];
        for i in 0..du {
            kv[i] = up[i] - (0..dx).map(|j| k[(i, j)] * x0[j]).sum::<f64>();
        }
    }
    Ok(out)
}

/// `f` over `items` in parallel (in order, as `par_iter` gives them), telling `tick` on the
/// calling thread, each time one finishes, how many have, which one it was and `note` of its
/// result: the parallel work runs on a scoped thread, the calling thread only counts.
pub(super) fn par_map_counted<T: Sync, R: Send, M: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync + Send,
    note: impl Fn(&R) -> M + Sync + Send,
    tick: &mut dyn FnMut(u64, usize, M),
) -> Vec<R> {
    let (tx, rx) = std::sync::mpsc::channel::<(usize, M)>();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            items
                .par_iter()
                .enumerate()
                .map(|(i, x)| {
                    let r = f(x);
                    let _ = tx.send((i, note(&r)));
                    r
                })
                .collect::<Vec<R>>()
        });
        // The loop ends when the worker is done and its sender dropped.
        for (done, (i, m)) in rx.iter().enumerate() {
            tick(done as u64 + 1, i, m);
        }
        match worker.join() {
            Ok(v) => v,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// iLQG from each of `placements`, in parallel, and the cloning data of its final controller
/// ([`teacher_data`]), in placement order; `tick` is told, as each finishes, how many have,
/// its index and how it fared (None: an error, or cancelled).
pub(super) fn teachers(
    ctx: &TrialContext<'_>,
    placements: &[Placement],
    cfg: &DataConfig,
    cancel: &AtomicBool,
    tick: &mut dyn FnMut(u64, usize, Option<TeacherOutcome>),
) -> Vec<Result<Teacher, ExperimentError>> {
    par_map_counted(
        placements,
        |p| teacher_data(ctx, p, cfg, cancel),
        |r| r.as_ref().ok().map(|t| t.0),
        tick,
    )
}

/// The cloning data of `per`, the teachers of the first `per.len()` of `placements` (each
/// its outcome, rollout states and controller): their rollouts in placement order, the
/// noise-free one first, each placement with its own reference (index = its position),
/// labelled with its mean actions and precisions ([`BcRollout::from_teacher`]); and each
/// teacher's outcome and controller.
pub(super) fn assemble(
    placements: &[Placement],
    per: Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>,
    layout: StateLayout,
) -> (BcData, Vec<TeacherOutcome>, Vec<LinearGaussian>) {
    let mut data = BcData::new(layout);
    let mut ok = Vec::with_capacity(per.len());
    let mut controllers = Vec::with_capacity(per.len());
    for (p, (outcome, states, controller)) in placements.iter().zip(per) {
        ok.push(outcome);
        let r = data.add_reference(p.plan.reference.ee.clone());
        for s in states {
            data.rollouts
                .push(BcRollout::from_teacher(r, s, &controller));
        }
        controllers.push(controller);
    }
    (data, ok, controllers)
}

/// The trainers of `per` apart, and the rest as [`assemble`] takes it.
pub(super) fn split_trainers(
    per: Vec<Teacher>,
) -> (
    Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>,
    Vec<Trainer>,
) {
    per.into_iter()
        .map(|(o, s, t)| ((o, s, t.controller().clone()), t))
        .unzip()
}

/// The records of `units` from `given` (each unit once, as the merge checked), in order, as
/// [`assemble`] takes them.
pub(super) fn from_records(
    given: &[TeacherRecord],
    units: std::ops::Range<u64>,
) -> Result<Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>, ExperimentError> {
    units
        .map(|u| {
            given
                .iter()
                .find(|r| r.unit == u)
                .map(|r| (r.outcome, r.states.clone(), r.controller.clone()))
                .ok_or_else(|| {
                    ExperimentError::BadInput(format!(
                        "the shards hold no teacher of unit {u}; run every shard of the run"
                    ))
                })
        })
        .collect()
}

/// A shard's run: the teachers of its units (training placements, then auxiliary ones, as
/// [`crate::experiment::Shard::takes`] picks them), in parallel, reported with their records
/// ([`GeneralizeReport::shard_teachers`]) and no network.
pub(super) fn shard_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    shard: crate::experiment::Shard,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<GeneralizeReport, ExperimentError> {
    let train = opts.train as u64;
    let units: Vec<u64> = (0..train + opts.pretrain as u64)
        .filter(|&u| shard.takes(u))
        .collect();
    let placements: Vec<Placement> = units
        .iter()
        .map(|&u| match u.checked_sub(train) {
            None => drawn.split.placements[u as usize].clone(),
            Some(j) => drawn.aux.placements[j as usize].clone(),
        })
        .collect();
    let n = units.len() as u64;
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: 0,
        total: n,
        message: format!("shard {shard}: iLQG on {n} of the run's teachers"),
        map: None,
    });
    let per = teachers(ctx, &placements, &opts.data, cancel, &mut |done, _, _| {
        progress(GeneralizeProgress {
            phase: "ilqg",
            done,
            total: n,
            message: format!("shard {shard}: iLQG: {done} of {n} teachers done"),
            map: None,
        })
    });
    let mut records = Vec::with_capacity(units.len());
    for (&unit, r) in units.iter().zip(per) {
        let (outcome, states, trainer) = r?;
        records.push(TeacherRecord {
            unit,
            outcome,
            states,
            controller: trainer.controller().clone(),
        });
    }
    let count = |aux: bool| {
        let of: Vec<&TeacherRecord> = records
            .iter()
            .filter(|r| (r.unit >= train) == aux)
            .collect();
        SplitCount {
            successes: of.iter().filter(|r| r.outcome.success).count() as u64,
            total: of.len() as u64,
        }
    };
    let outcomes: Vec<TeacherOutcome> = records
        .iter()
        .filter(|r| r.unit < train)
        .map(|r| r.outcome)
        .collect();
    Ok(GeneralizeReport {
        task: ctx.spec.name.clone(),
        rect: drawn.rect,
        rejected: (drawn.split.rejected.len() + drawn.aux.rejected.len()) as u64,
        teacher: count(false),
        teacher_rollouts: teacher_rollouts(&outcomes),
        warm_teachers: warm_teachers(&outcomes),
        pretrain_teacher: count(true),
        results: Vec::new(),
        mp_pd: None,
        timings: GeneralizeTimings::default(),
        noise: ctx.spec.noise.clone(),
        protocol: Protocol::of(opts, &ctx.spec.noise),
        cancelled: None,
        shard: Some(ShardPart {
            shard,
            units,
            of: train + opts.pretrain as u64,
        }),
        shard_teachers: records,
    })
}

/// Refuse a teacher record (read from a shard file) whose controller or states are not of
/// this arm's sizes (dX = `dx`, dU = `du`) or not of one horizon.
pub(super) fn check_record(r: &TeacherRecord, dx: usize, du: usize) -> Result<(), ExperimentError> {
    let c = &r.controller;
    let square =
        |m: &[nalgebra::DMatrix<f64>]| m.len() == c.t && m.iter().all(|m| m.shape() == (du, du));
    let ok = (c.dx, c.du) == (dx, du)
        && c.t > 0
        && c.k_mat.len() == c.t
        && c.k_mat.iter().all(|k| k.shape() == (du, dx))
        && c.k_vec.len() == c.t
        && c.k_vec.iter().all(|k| k.len() == du)
        && square(&c.cov)
        && square(&c.chol)
        && square(&c.inv_cov)
        && !r.states.is_empty()
        && r.states
            .iter()
            .all(|s| !s.is_empty() && s.len() <= c.t && s.iter().all(|x| x.len() == dx));
    if ok {
        Ok(())
    } else {
        Err(ExperimentError::BadInput(format!(
            "the shards' teacher of unit {} is not of this arm (dX {dx}, dU {du}) or not of one \
             horizon; run its shard again",
            r.unit
        )))
    }
}

/// The training placements' teachers as the run's shards trained them (`given`, every unit
/// once).
pub(super) fn given_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    given: &[TeacherRecord],
) -> Result<Taught, ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let expected = (opts.train + opts.pretrain) as u64;
    if given.len() as u64 != expected {
        return Err(ExperimentError::BadInput(format!(
            "the shards hold {} teachers, the run has {expected} ({} training, {} auxiliary \
             placements); merge the shards of this run",
            given.len(),
            opts.train,
            opts.pretrain
        )));
    }
    for r in given {
        check_record(r, layout.dx(), layout.dof)?;
    }
    let per = from_records(given, 0..opts.train as u64)?;
    let (data, outcomes, controllers) =
        assemble(&drawn.split.placements[..opts.train], per, layout);
    Ok(Taught {
        indices: (0..opts.train).collect(),
        data,
        outcomes,
        controllers,
        trainers: Vec::new(),
    })
}

/// Phase 1: iLQG on the training placements (those of `teachers_only` when set), in
/// parallel, the map redrawn as each teacher finishes. Cancelled, it keeps the teachers that
/// finished, and is `Err(Cancelled)` when there are none.
pub(super) fn train_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<Taught, ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let indices: Vec<usize> = match &opts.teachers_only {
        Some(only) => only.iter().copied().filter(|&i| i < opts.train).collect(),
        None => (0..opts.train).collect(),
    };
    let train_p: Vec<Placement> = indices
        .iter()
        .map(|&i| drawn.split.placements[i].clone())
        .collect();
    let train = indices.len();
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: 0,
        total: train as u64,
        message: format!("iLQG on {train} training placements"),
        map: None,
    });
    let mut so_far: Vec<Option<TeacherOutcome>> = vec![None; opts.train];
    let per = teachers(
        ctx,
        &train_p,
        &opts.data,
        cancel,
        &mut |done, i, outcome| {
            so_far[indices[i]] = outcome;
            progress(GeneralizeProgress {
                phase: "ilqg",
                done,
                total: train as u64,
                message: format!("iLQG: {done} of {train} training placements done"),
                map: Some(GeneralizeMap::of(
                    &drawn.rect,
                    &drawn.split,
                    opts.train,
                    &so_far,
                )),
            })
        },
    );
    // The finished teachers: all of them unless cancelled.
    let (mut kept, mut kept_p, mut kept_i) = (Vec::new(), Vec::new(), Vec::new());
    for ((r, p), i) in per.into_iter().zip(train_p).zip(indices) {
        match r {
            Ok(t) => {
                kept.push(t);
                kept_p.push(p);
                kept_i.push(i);
            }
            Err(ExperimentError::Cancelled) => {}
            Err(e) => return Err(e),
        }
    }
    if kept.is_empty() {
        check(cancel)?;
    }
    let (per, trainers) = split_trainers(kept);
    let (data, outcomes, controllers) = assemble(&kept_p, per, layout);
    let taught = Taught {
        indices: kept_i,
        data,
        outcomes,
        controllers,
        trainers,
    };
    let ok = taught.outcomes.iter().filter(|o| o.success).count();
    let rollouts = teacher_rollouts(&taught.outcomes);
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: taught.outcomes.len() as u64,
        total: train as u64,
        message: format!(
            "iLQG succeeded on {ok}/{}; their noisy rollouts on {}/{}",
            taught.outcomes.len(),
            rollouts.successes,
            rollouts.total
        ),
        map: Some(GeneralizeMap::of(
            &drawn.rect,
            &drawn.split,
            opts.train,
            &known(&taught),
        )),
    });
    Ok(taught)
}

/// The teachers' noisy cloning rollouts that succeeded, out of all of them.
pub(super) fn teacher_rollouts(outcomes: &[TeacherOutcome]) -> SplitCount {
    SplitCount {
        successes: outcomes.iter().map(|o| o.rollouts.successes).sum(),
        total: outcomes.iter().map(|o| o.rollouts.total).sum(),
    }
}

/// The successful teachers that are the warm start alone.
pub(super) fn warm_teachers(outcomes: &[TeacherOutcome]) -> u64 {
    outcomes
        .iter()
        .filter(|o| o.success && o.iterations == 0)
        .count() as u64
}

/// The teachers' outcomes of `taught`, by training placement, as the map takes them.
pub(super) fn known(taught: &Taught) -> Vec<Option<TeacherOutcome>> {
    let n = taught.indices.last().map_or(0, |&i| i + 1);
    let mut k = vec![None; n];
    for (&i, &o) in taught.indices.iter().zip(&taught.outcomes) {
        k[i] = Some(o);
    }
    k
}
