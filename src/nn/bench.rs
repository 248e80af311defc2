//! `fitbench bench nn`: forward-pass and training-step times of both network kinds on seeded
//! synthetic inputs (7 DoF, T = 100), built outside the timed loops. Also used by
//! `benches/nn.rs`.

use std::time::Instant;

use candle_core::Tensor;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::{
    BcConfig, BcData, BcRollout, Net, NetConfig, NetDType, NetInputs, NetKind, NetPolicy, NnError,
};
use crate::control::Policy;
use crate::seed::{Purpose, SeedTree};
use crate::sim::StateLayout;

/// Horizon of the synthetic reference.
pub const HORIZON: usize = 100;
/// Rows of the batched forward pass.
pub const BATCH: usize = 256;
/// Rows of one training step.
pub const TRAIN_BATCH: usize = 64;

/// Seeded synthetic inputs for one network kind: a network (f32, default architecture, an
/// identity-free normalisation of plausible scale), a reference, states and steps.
pub struct Setup {
    /// The network.
    pub net: Net,
    /// Its rollout policy on `reference`.
    pub policy: NetPolicy,
    /// The reference (T = [`HORIZON`] points).
    pub reference: Vec<[f64; 9]>,
    /// [`BATCH`] states (dX = 32).
    pub states: Vec<Vec<f64>>,
    /// The step of each state.
    pub steps: Vec<usize>,
    /// The batch as tensors.
    pub inputs: NetInputs,
}

impl Setup {
    /// Build the inputs of `kind` from `seed` (stream [`Purpose::Misc`] `[0xBE4C, kind]`).
    pub fn new(kind: NetKind, seed: SeedTree) -> Result<Setup, NnError> {
        let layout = StateLayout::new(7);
        let mut net = Net::new(&NetConfig::of_kind(kind), layout, NetDType::F32, &seed)?;
        let mut rng = seed.rng(Purpose::Misc, &[0xBE4C, kind as u64]);
        let mut g = move |s: f64| (2.0 * rng.random::<f64>() - 1.0) * s;
        let reference: Vec<[f64; 9]> = (0..HORIZON)
            .map(|t| {
                let a = t as f64 * 0.003;
                std::array::from_fn(|c| 0.4 + a + 0.02 * (c / 3) as f64 + 0.001 * c as f64)
            })
            .collect();
        let states: Vec<Vec<f64>> = (0..BATCH)
            .map(|j| {
                let t = j % HORIZON;
                let mut x = vec![0.0; layout.dx()];
                for i in 0..7 {
                    x[i] = g(1.5);
                    x[7 + i] = g(0.5);
                }
                for c in 0..9 {
                    x[layout.points() + c] = reference[t][c] + g(0.01);
                    x[layout.point_vels() + c] = g(0.05);
                }
                x
            })
            .collect();
        let steps: Vec<usize> = (0..BATCH).map(|j| j % HORIZON).collect();
        let mut norm = net.normalization().clone();
        norm.fitted = true;
        norm.x_std = (0..layout.dx())
            .map(|i| {
                if i < 7 {
                    0.9
                } else if i < 14 {
                    0.3
                } else {
                    0.05
                }
            })
            .collect();
        norm.x_mean[layout.points()..layout.points() + 9].fill(0.5);
        norm.d_rms = vec![0.02; 9];
        norm.u_std = vec![10.0; 7];
        net.set_normalization(norm)?;
        let xs: Vec<&[f64]> = states.iter().map(Vec::as_slice).collect();
        let refs: Vec<&[[f64; 9]]> = vec![&reference; BATCH];
        let inputs = net.inputs(&xs, &steps, &refs)?;
        let policy = net.policy(reference.clone())?;
        Ok(Setup {
            net,
            policy,
            reference,
            states,
            steps,
            inputs,
        })
    }

    /// One action through the policy path (plain f64), state `j` of the batch.
    pub fn act(&self, j: usize, u: &mut [f64]) {
        let j = j % BATCH;
        self.policy
            .act(self.steps[j], &self.states[j], &[0.0; 7], u);
    }

    /// The whole batch through candle.
    pub fn forward_batch(&self) -> Result<Tensor, NnError> {
        Ok(self.net.forward(&self.inputs)?.u)
    }

    /// Row `j` alone through candle (the baseline the policy path is compared with).
    pub fn forward_one_candle(&self, j: usize) -> Result<Tensor, NnError> {
        let j = j % BATCH;
        let inp = NetInputs {
            x: self.inputs.x.narrow(0, j, 1)?,
            d: self
                .inputs
                .d
                .as_ref()
                .map(|d| d.narrow(0, j, 1))
                .transpose()?,
        };
        Ok(self.net.forward(&inp)?.u)
    }
}

/// One Adam step on a [`TRAIN_BATCH`] minibatch, as [`super::train_bc`] takes it.
pub struct TrainStep {
    inner: super::train::StepBench,
}

impl TrainStep {
    /// From a [`Setup`]'s first [`TRAIN_BATCH`] rows, with zero targets.
    pub fn new(setup: &Setup) -> Result<TrainStep, NnError> {
        let layout = setup.net.layout();
        let mut data = BcData::new(layout);
        let r = data.add_reference(setup.reference.clone());
        let n = TRAIN_BATCH.min(setup.states.len());
        data.rollouts.push(BcRollout {
            reference: r,
            x: setup.states[..n].to_vec(),
            u: vec![vec![0.0; layout.du()]; n],
            prc: Vec::new(),
        });
        let cfg = BcConfig {
            batch_size: TRAIN_BATCH,
            ..BcConfig::default()
        };
        Ok(TrainStep {
            inner: super::train::StepBench::new(&setup.net, &data, &cfg)?,
        })
    }

    /// Forward, loss, backward, Adam update.
    pub fn step(&mut self) -> Result<(), NnError> {
        self.inner.step();
        Ok(())
    }
}

/// The figures of one kind. Times are medians of repeated timed loops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NnKindBench {
    /// `attention` or `mlp`.
    pub kind: String,
    /// Scalar parameters.
    pub parameters: usize,
    /// One action through the rollout policy (plain f64), microseconds.
    pub act_us: f64,
    /// On-CPU time of one action (us, Linux schedstat).
    pub act_cpu_us: Option<f64>,
    /// One row through candle (f32), microseconds: the baseline of `act_us`.
    pub candle_one_us: f64,
    /// [`BATCH`] rows through candle in one call, milliseconds.
    pub candle_batch_ms: f64,
    /// [`BATCH`] rows through candle, per row, microseconds.
    pub candle_batch_row_us: f64,
    /// One training step (forward, backward, Adam) on [`TRAIN_BATCH`] rows, milliseconds.
    pub train_step_ms: f64,
    /// CPU time of one training step over every thread of the process (ms, getrusage;
    /// excludes waiting for a core).
    pub train_step_cpu_ms: Option<f64>,
}

/// `fitbench bench nn`: both kinds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NnBenchReport {
    /// Rows of the batched forward pass.
    pub batch: usize,
    /// Rows of a training step.
    pub train_batch: usize,
    /// Per kind: attention, then mlp.
    pub kinds: Vec<NnKindBench>,
}

fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// The CPU time of every thread of the process (user and system), ns.
fn process_cpu_ns() -> Option<u64> {
    // SAFETY: getrusage only writes the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return None;
    }
    let ns = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1000;
    Some(ns(ru.ru_utime) + ns(ru.ru_stime))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median over `rounds` of the mean time per call (us) of `reps` calls; with the CPU time
/// `clock` reads (ns).
fn time<F: FnMut() -> Result<(), NnError>>(
    rounds: usize,
    reps: usize,
    clock: fn() -> Option<u64>,
    mut f: F,
) -> Result<(f64, Option<f64>), NnError> {
    f()?;
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let c0 = clock();
        let t0 = Instant::now();
        for _ in 0..reps {
            f()?;
        }
        let dt = t0.elapsed().as_secs_f64() * 1e6 / reps as f64;
        if let (Some(a), Some(b)) = (c0, clock()) {
            cpu.push((b - a) as f64 * 1e-3 / reps as f64);
        }
        wall.push(dt);
    }
    let cpu = (cpu.len() == rounds).then(|| median(cpu));
    Ok((median(wall), cpu))
}

/// Measure both kinds (`scale` multiplies the repetitions: 1 for the CLI).
pub fn run(seed: SeedTree, scale: usize) -> Result<NnBenchReport, NnError> {
    let scale = scale.max(1);
    let mut kinds = Vec::new();
    for kind in [NetKind::Attention, NetKind::Mlp] {
        let s = Setup::new(kind, seed)?;
        let mut u = [0.0; 7];
        let mut j = 0;
        let (act_us, act_cpu) = time(9, 2000 * scale, thread_cpu_ns, || {
            s.act(j, &mut u);
            j += 1;
            Ok(())
        })?;
        let (candle_one_us, _) = time(5, 100 * scale, thread_cpu_ns, || {
            s.forward_one_candle(j)?;
            j += 1;
            Ok(())
        })?;
        let (batch_us, _) = time(5, 10 * scale, thread_cpu_ns, || {
            s.forward_batch().map(|_| ())
        })?;
        let mut step = TrainStep::new(&s)?;
        let (step_us, step_cpu) = time(5, 20 * scale, process_cpu_ns, || step.step())?;
        kinds.push(NnKindBench {
            kind: kind.name().into(),
            parameters: s.net.parameter_count(),
            act_us,
            act_cpu_us: act_cpu,
            candle_one_us,
            candle_batch_ms: batch_us * 1e-3,
            candle_batch_row_us: batch_us / BATCH as f64,
            train_step_ms: step_us * 1e-3,
            train_step_cpu_ms: step_cpu.map(|c| c * 1e-3),
        });
    }
    Ok(NnBenchReport {
        batch: BATCH,
        train_batch: TRAIN_BATCH,
        kinds,
    })
}
