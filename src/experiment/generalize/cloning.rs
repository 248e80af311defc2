//! Cloning the teachers into the networks: the cloning data, pre-training, the DAgger rounds
//! and the guided-policy-search rounds.

use super::*;

/// The cloning data of `placements` (pre-training's, and the tests'): iLQG from each, in
/// parallel, then the states of its final controller's rollouts drawn as `cfg` says
/// (`assemble`). Also each teacher's success and the trained teachers. `tick` is told
/// how many teachers are done as each finishes.
pub fn cloning_data(
    ctx: &TrialContext<'_>,
    placements: &[Placement],
    layout: StateLayout,
    cfg: &DataConfig,
    cancel: &AtomicBool,
    tick: &mut dyn FnMut(u64),
) -> Result<(BcData, Vec<TeacherOutcome>, Vec<Trainer>), ExperimentError> {
    let per: Vec<Teacher> = teachers(ctx, placements, cfg, cancel, &mut |done, _, _| tick(done))
        .into_iter()
        .collect::<Result<_, _>>()?;
    let (per, trainers) = split_trainers(per);
    let (data, outcomes, _) = assemble(placements, per, layout);
    Ok((data, outcomes, trainers))
}

/// The network acting, with the teacher's exploration noise L_t eps_t added (the teacher's
/// covariance is what its own samples explored with). `net` has noise scale 0.
pub(super) struct NoisyNet<'a> {
    net: &'a crate::nn::NetPolicy,
    teacher: &'a LinearGaussian,
}

impl Policy for NoisyNet<'_> {
    fn servo(&self) -> Option<&crate::control::JointServo> {
        self.net.servo()
    }

    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        let du = u.len();
        self.net.act(t, x, eps, u);
        let l = &self.teacher.chol[t.min(self.teacher.t.saturating_sub(1))];
        for i in 0..du {
            for j in 0..=i {
                u[i] += l[(i, j)] * eps[j];
            }
        }
    }
}

/// The states `net` visits from placement `p` (training or auxiliary, `teacher` its own) in
/// DAgger round `round`: `rollouts` rollouts, the first noise-free, each cut at its first
/// step whose end-effector points are more than `radius_mm` from the teacher's noise-free
/// rollout at that step (0 = not cut; an empty rollout is dropped).
pub(super) fn net_states(
    ctx: &TrialContext<'_>,
    net: &Net,
    (p, teacher): (&Placement, &LinearGaussian),
    sim_cfg: &SimConfig,
    round: usize,
    (n_rollouts, radius_mm): (usize, f64),
) -> Result<Vec<Vec<Vec<f64>>>, ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let cell = placement_cell(ctx, p, sim_cfg)?;
    let du = cell.layout().du();
    let mut policy = net
        .policy(p.plan.reference.ee.clone())
        .and_then(|p| p.with_noise_std(vec![0.0; du]))
        .map_err(nn_err)?;
    policy.servo = placement_servo(ctx, p, &cell);
    let noisy = NoisyNet {
        net: &policy,
        teacher,
    };
    let t = p.plan.reference.q.len();
    let layout = cell.layout();
    let own = rollout(&cell, teacher, &Noise::zeros(t, du), t)
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
    let own: Vec<Vec<f64>> = (0..own.t).map(|s| own.x_row(s).to_vec()).collect();
    let mut out = Vec::with_capacity(n_rollouts);
    for s in 0..n_rollouts as u64 {
        let r = if s == 0 {
            rollout(&cell, &policy, &Noise::zeros(t, du), t)
        } else {
            // Paths disjoint from the training iterations' and the teacher samples'.
            let noise = Noise::draw(&p.tree, &[p.trial, 2 << 40, round as u64, s], t, du, 2.0);
            rollout(&cell, &noisy, &noise, t)
        }
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
        let states: Vec<Vec<f64>> = (0..r.t).map(|s| r.x_row(s).to_vec()).collect();
        let n = trusted_prefix(layout, &states, &own, radius_mm);
        if n > 0 {
            out.push(states[..n].to_vec());
        }
    }
    Ok(out)
}

/// How many leading steps of `states` stay within `radius_mm` of `teacher` (one state per
/// step, both in `layout`): the steps before the first one at which any of the three
/// end-effector points is farther than `radius_mm` from the teacher's at the same step, at
/// most the shorter length. `radius_mm <= 0` keeps every step both have.
pub fn trusted_prefix(
    layout: StateLayout,
    states: &[Vec<f64>],
    teacher: &[Vec<f64>],
    radius_mm: f64,
) -> usize {
    let o = layout.points();
    let apart_mm = |a: &[f64], b: &[f64]| -> f64 {
        (0..3)
            .map(|k| {
                (0..3)
                    .map(|c| (a[o + 3 * k + c] - b[o + 3 * k + c]).powi(2))
                    .sum::<f64>()
            })
            .fold(0.0f64, f64::max)
            .sqrt()
            * 1e3
    };
    states
        .iter()
        .zip(teacher)
        .take_while(|(a, b)| radius_mm <= 0.0 || apart_mm(a, b) <= radius_mm)
        .count()
}

pub(super) fn nn_err(e: crate::nn::NnError) -> ExperimentError {
    match e {
        crate::nn::NnError::Cancelled { .. } => ExperimentError::Cancelled,
        e => ExperimentError::BadInput(format!("network: {e}")),
    }
}

/// The networks of the run after its teachers: pre-training, cloning, the guided-policy-search
/// and DAgger rounds, and the evaluation from every placement. Returns each policy's report
/// and how the auxiliary teachers fared.
pub(super) fn networks(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    (drawn, taught): (&Drawn, &Taught),
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
    timings: &mut GeneralizeTimings,
) -> Result<(Vec<PolicyReport>, SplitCount), ExperimentError> {
    let train_p = &drawn.split.placements[..opts.train];
    let t0 = Instant::now();
    let (mut nets, aux_teachers, pretrain_teacher) =
        pretrained_nets(ctx, opts, tree, &drawn.aux, cancel, progress)?;
    timings.pretrain_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    for (net, &kind) in nets.iter_mut().zip(&opts.policies) {
        fit_net(
            (net, kind),
            &taught.data,
            (&opts.bc, &tree.child(2)),
            "cloning",
            cancel,
            progress,
        )?;
    }
    timings.cloning_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    // Guided-policy-search rounds, each network with its own copy of the teachers (they
    // move toward the network they guide).
    // Without rounds every network keeps the original teachers (no copies).
    let t0 = Instant::now();
    let mut guided: Vec<Vec<LinearGaussian>> = Vec::with_capacity(nets.len());
    for (ni, (net, &kind)) in nets.iter_mut().zip(&opts.policies).enumerate() {
        if opts.gps_rounds == 0 {
            guided.push(taught.controllers.clone());
            continue;
        }
        let mut trainers = taught.trainers.clone();
        gps_rounds(
            ctx,
            opts,
            (net, kind),
            (train_p, &mut trainers),
            &tree.child(6).child(ni as u64),
            cancel,
            progress,
        )?;
        guided.push(controllers(&trainers));
    }
    timings.gps_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    let t0 = Instant::now();
    let mut relabels = Vec::with_capacity(nets.len());
    for (ni, (net, &kind)) in nets.iter_mut().zip(&opts.policies).enumerate() {
        let dagger = Dagger {
            opts,
            train_p,
            teachers: &guided[ni],
            aux: &drawn.aux.placements,
            aux_teachers: &aux_teachers,
            tree: &tree.child(5).child(ni as u64),
        };
        relabels.push(dagger.run(ctx, net, kind, &taught.data, cancel, progress)?);
    }
    timings.dagger_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    let t0 = Instant::now();
    let mut results = Vec::new();
    for ((net, &kind), &relabelled) in nets.iter().zip(&opts.policies).zip(&relabels) {
        results.push(evaluate_all(
            ctx,
            net,
            kind,
            &drawn.split.placements,
            &taught.outcomes,
            relabelled,
            progress,
        )?);
        check(cancel)?;
    }
    timings.evaluation_s = t0.elapsed().as_secs_f64();
    Ok((results, pretrain_teacher))
}

/// [`train_bc`] of `net` (of `kind`) on `data` with `bc` from the stream `tree`, each epoch
/// reported as phase `phase`; `cancel` stops it between epochs.
pub(super) fn fit_net(
    (net, kind): (&mut Net, NetKind),
    data: &BcData,
    (bc, tree): (&BcConfig, &SeedTree),
    phase: &'static str,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(), ExperimentError> {
    train_bc(net, data, bc, tree, &mut |e| {
        progress(GeneralizeProgress {
            phase,
            done: e.epoch as u64 + 1,
            total: bc.max_epochs as u64,
            message: format!("{} epoch {}: val {:.4}", kind.name(), e.epoch, e.val_loss),
            map: None,
        });
        !cancel.load(Ordering::Relaxed)
    })
    .map_err(nn_err)?;
    Ok(())
}

/// The controllers of `trainers`, in order.
pub(super) fn controllers(trainers: &[Trainer]) -> Vec<LinearGaussian> {
    trainers.iter().map(|t| t.controller().clone()).collect()
}

/// Phase 2: the networks (one per policy, `tree.child(4)`), pre-trained (`tree.child(1)`) on
/// the auxiliary placements' teachers when there are any. Returns them, the auxiliary
/// teachers' controllers (kept only for the DAgger rounds) and how many reached their goal.
pub(super) fn pretrained_nets(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    aux: &Placements,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(Vec<Net>, Vec<LinearGaussian>, SplitCount), ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let aux_data = if let (Some(given), true) = (&opts.teachers_given, opts.pretrain > 0) {
        let (train, pretrain) = (opts.train as u64, opts.pretrain as u64);
        let per = from_records(given, train..train + pretrain)?;
        Some(assemble(&aux.placements, per, layout))
    } else if opts.pretrain > 0 {
        progress(GeneralizeProgress {
            phase: "pretrain",
            done: 0,
            total: opts.pretrain as u64,
            message: format!("iLQG on {} auxiliary placements", opts.pretrain),
            map: None,
        });
        let per: Vec<Teacher> = teachers(
            ctx,
            &aux.placements,
            &opts.data,
            cancel,
            &mut |done, _, _| {
                progress(GeneralizeProgress {
                    phase: "pretrain",
                    done,
                    total: opts.pretrain as u64,
                    message: format!(
                        "iLQG: {done} of {} auxiliary placements done",
                        opts.pretrain
                    ),
                    map: None,
                })
            },
        )
        .into_iter()
        .collect::<Result<_, _>>()?;
        Some(assemble(&aux.placements, split_trainers(per).0, layout))
    } else {
        None
    };
    let pretrain_teacher = SplitCount {
        successes: aux_data
            .as_ref()
            .map_or(0, |d| d.1.iter().filter(|o| o.success).count() as u64),
        total: opts.pretrain as u64,
    };
    let (aux_data, aux_teachers) = match aux_data {
        Some((d, _, ts)) if opts.dagger > 0 => (Some(d), ts),
        Some((d, _, _)) => (Some(d), Vec::new()),
        None => (None, Vec::new()),
    };
    let mut nets = Vec::new();
    for &kind in &opts.policies {
        let mut net = Net::new(
            &NetConfig {
                kind,
                ..opts.net.clone()
            },
            layout,
            NetDType::F32,
            &tree.child(4),
        )
        .map_err(nn_err)?;
        if let Some(d) = &aux_data {
            fit_net(
                (&mut net, kind),
                d,
                (&opts.bc, &tree.child(1)),
                "pretrain",
                cancel,
                progress,
            )?;
        }
        nets.push(net);
    }
    Ok((nets, aux_teachers, pretrain_teacher))
}

/// Phase 4, the DAgger rounds of one network: what it relabels from, and its streams
/// (`tree.child(round)`).
pub(super) struct Dagger<'a> {
    opts: &'a GeneralizeOptions,
    train_p: &'a [Placement],
    /// The training placements' teachers (after the guided rounds), in order.
    teachers: &'a [LinearGaussian],
    aux: &'a [Placement],
    /// The auxiliary placements' teachers, in order (empty without DAgger rounds).
    aux_teachers: &'a [LinearGaussian],
    tree: &'a SeedTree,
}

impl Dagger<'_> {
    /// `opts.dagger` rounds on `net` from the cloning data `train_data`: in each, the network's
    /// rollouts from every training and auxiliary placement relabelled by its teacher and
    /// added to the data, then the network fine-tuned on all of it. Returns the states
    /// relabelled.
    fn run(
        &self,
        ctx: &TrialContext<'_>,
        net: &mut Net,
        kind: NetKind,
        train_data: &BcData,
        cancel: &AtomicBool,
        progress: &mut dyn FnMut(GeneralizeProgress),
    ) -> Result<Relabelled, ExperimentError> {
        let opts = self.opts;
        let sim_cfg =
            SimConfig::from_task(ctx.spec).map_err(|e| ExperimentError::BadInput(e.to_string()))?;
        let mut data = train_data.clone();
        // (placement, teacher, index of its reference in `data`): the training placements
        // (train_data holds their references 0..train, in order), then the auxiliary ones,
        // whose references are added after them.
        let mut relabel: Vec<(&Placement, &LinearGaussian, usize)> = self
            .train_p
            .iter()
            .zip(self.teachers)
            .enumerate()
            .map(|(i, (p, t))| (p, t, i))
            .collect();
        if opts.dagger > 0 {
            for (p, t) in self.aux.iter().zip(self.aux_teachers) {
                let r = data.add_reference(p.plan.reference.ee.clone());
                relabel.push((p, t, r));
            }
        }
        let mut relabelled = Relabelled::default();
        for round in 0..opts.dagger {
            progress(GeneralizeProgress {
                phase: "dagger",
                done: round as u64,
                total: opts.dagger as u64,
                message: format!(
                    "{} round {}: {} rollouts from each training and auxiliary placement",
                    kind.name(),
                    round + 1,
                    opts.dagger_rollouts.max(1)
                ),
                map: None,
            });
            let visited: Vec<Vec<Vec<Vec<f64>>>> = relabel
                .par_iter()
                .map(|&(p, teacher, _)| {
                    net_states(
                        ctx,
                        net,
                        (p, teacher),
                        &sim_cfg,
                        round,
                        (opts.dagger_rollouts.max(1), opts.dagger_radius_mm),
                    )
                })
                .collect::<Result<_, _>>()?;
            for (states, &(_, teacher, r)) in visited.into_iter().zip(&relabel) {
                for s in states {
                    let n = s.len() as u64;
                    if r < opts.train {
                        relabelled.training += n;
                    } else {
                        relabelled.auxiliary += n;
                    }
                    data.rollouts.push(BcRollout::from_teacher(r, s, teacher));
                }
            }
            check(cancel)?;
            let sub = self.tree.child(round as u64);
            train_bc(net, &data, &opts.bc, &sub, &mut |e| {
                progress(GeneralizeProgress {
                    phase: "dagger",
                    done: round as u64,
                    total: opts.dagger as u64,
                    message: format!(
                        "{} round {} epoch {}: val {:.4}",
                        kind.name(),
                        round + 1,
                        e.epoch,
                        e.val_loss
                    ),
                    map: None,
                });
                !cancel.load(Ordering::Relaxed)
            })
            .map_err(nn_err)?;
        }
        Ok(relabelled)
    }
}

/// `opts.gps_rounds` rounds of guided policy search for `net` (of `kind`) from the training
/// placements `train_p` and their teachers `trainers` (in order), BADMM style (the reference's
/// `algorithm_badmm` with a fixed policy weight): per round, in parallel over the placements,
/// the network is linearised along its teacher's noise-free trajectory ([`linearise`]) and
/// the teacher takes one iLQG step (fresh samples, dynamics fit, the usual KL bound to
/// itself) on its cost plus `opts.gps_weight` times the network term
/// ([`crate::gps::QuadCost::add_policy_penalty`], [`Trainer::iterate_toward`]), so it keeps
/// improving its cost while moving toward what the network does; a step that loses the
/// teacher's success, ends farther from the goal, or whose eta search gives out is not
/// taken (the teacher stays as it was). Then the network is fine-tuned (streams
/// `tree.child(round)`) on the new teachers' rollouts (noise paths `[trial, 3 2^40, round,
/// s]`), continuing from its weights.
pub(super) fn gps_rounds(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    (net, kind): (&mut Net, NetKind),
    (train_p, trainers): (&[Placement], &mut [Trainer]),
    tree: &SeedTree,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(), ExperimentError> {
    use crate::gps::GpsError;
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let du = layout.du();
    let rounds = opts.gps_rounds as u64;
    for round in 0..rounds {
        if cancel.load(Ordering::Relaxed) {
            return Err(ExperimentError::Cancelled);
        }
        progress(GeneralizeProgress {
            phase: "gps",
            done: round,
            total: rounds,
            message: format!(
                "{} round {}: an iLQG step toward the network on {} placements",
                kind.name(),
                round + 1,
                train_p.len()
            ),
            map: None,
        });
        let per: Vec<(TeacherOutcome, RolloutStates)> = train_p
            .par_iter()
            .zip(trainers.par_iter_mut())
            .map(|(p, trainer)| {
                let err = |source| placement_err(ctx, p, source);
                let policy = net
                    .policy(p.plan.reference.ee.clone())
                    .and_then(|pol| pol.with_noise_std(vec![0.0; du]))
                    .map_err(nn_err)?;
                let eval = match trainer.last_eval.clone() {
                    Some(e) => e,
                    None => trainer.evaluate().map_err(err)?,
                };
                let states: Vec<Vec<f64>> = (0..trainer.controller().t)
                    .map(|s| eval.x_row(s).to_vec())
                    .collect();
                let anchor = linearise(&policy, &states, trainer.controller())?;
                let before = trainer.clone();
                let was = (eval.success, eval.final_distance_mm);
                match trainer.iterate_toward(Some((&anchor, opts.gps_weight))) {
                    // A teacher is a source of labels: a step that loses its success, or
                    // ends farther from the goal, is not taken (iLQG is not monotone;
                    // docs/decisions.md, "The generalization run's defaults, measured").
                    Ok(row) if row.success || (!was.0 && row.final_distance_mm <= was.1) => {}
                    Ok(_) => *trainer = before,
                    Err(TrainError::Gps(
                        GpsError::EtaDiverged { .. } | GpsError::FitSingular { .. },
                    )) => *trainer = before,
                    Err(e) => return Err(err(e)),
                }
                teacher_states(ctx, p, trainer, &[3 << 40, round], &opts.data)
            })
            .collect::<Result<_, _>>()?;
        let mut data = BcData::new(layout);
        let mut ok = 0;
        for ((p, (outcome, states)), trainer) in train_p.iter().zip(per).zip(trainers.iter()) {
            ok += u64::from(outcome.success);
            let r = data.add_reference(p.plan.reference.ee.clone());
            for st in states {
                data.rollouts
                    .push(BcRollout::from_teacher(r, st, trainer.controller()));
            }
        }
        train_bc(net, &data, &opts.bc, &tree.child(round), &mut |e| {
            progress(GeneralizeProgress {
                phase: "gps",
                done: round,
                total: rounds,
                message: format!(
                    "{} round {} (teachers {ok}/{}) epoch {}: val {:.4}",
                    kind.name(),
                    round + 1,
                    train_p.len(),
                    e.epoch,
                    e.val_loss
                ),
                map: None,
            });
            !cancel.load(Ordering::Relaxed)
        })
        .map_err(nn_err)?;
    }
    Ok(())
}
