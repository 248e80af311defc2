//! RRT-Connect in joint space (Kuffner and LaValle 2000), seeded, with kiddo k-d trees for
//! nearest neighbours and edges checked by [`CollisionWorld::motion_free`].

use std::time::Instant;

use kiddo::{MutableKdTree, SquaredEuclidean};
use rand::Rng as _;

use crate::scene::{CollisionWorld, Pairs, WorldScratch};
use crate::seed::Rng;

/// Dimension of the k-d tree points: joint vectors are padded up to it.
pub(crate) const KD_DIM: usize = 8;

/// One search tree: nodes stored flat (`dof` values each) with their parents.
struct Tree {
    dof: usize,
    nodes: Vec<f64>,
    parent: Vec<u32>,
    kd: MutableKdTree<f64, KD_DIM>,
}

fn kd_point(q: &[f64]) -> [f64; KD_DIM] {
    let mut p = [0.0; KD_DIM];
    for (k, v) in p.iter_mut().enumerate() {
        *v = if k < q.len() {
            q[k]
        } else {
            // Padding: a negligible copy of a real coordinate, so that the padded axes still
            // hold distinct values (kiddo splits leaves on them) without changing distances
            // by more than 1e-6 relative.
            q[k % q.len()] * 1e-6
        };
    }
    p
}

impl Tree {
    fn new(dof: usize, root: &[f64]) -> Tree {
        let mut t = Tree {
            dof,
            nodes: Vec::with_capacity(dof * 1024),
            parent: Vec::with_capacity(1024),
            kd: MutableKdTree::default(),
        };
        t.push(root, u32::MAX);
        t
    }
    fn len(&self) -> usize {
        self.parent.len()
    }
    fn node(&self, i: usize) -> &[f64] {
        &self.nodes[i * self.dof..(i + 1) * self.dof]
    }
    fn push(&mut self, q: &[f64], parent: u32) -> usize {
        let i = self.parent.len();
        self.nodes.extend_from_slice(q);
        self.parent.push(parent);
        // A construction error (a leaf that cannot split) only slows nearest queries: fall
        // back to the linear scan below if it ever happens.
        let _ = self.kd.add(&kd_point(q), i as u32);
        i
    }
    fn nearest(&self, q: &[f64]) -> usize {
        if self.kd.size() == self.len() {
            let r = self
                .kd
                .query(&kd_point(q))
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            return r.item as usize;
        }
        let mut best = (f64::INFINITY, 0);
        for i in 0..self.len() {
            let d: f64 = self
                .node(i)
                .iter()
                .zip(q)
                .map(|(a, b)| (a - b).powi(2))
                .sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
    /// Configurations from the root to node `i`.
    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        loop {
            out.push(self.node(i).to_vec());
            let p = self.parent[i];
            if p == u32::MAX {
                break;
            }
            i = p as usize;
        }
        out.reverse();
        out
    }
}

enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

/// Settings and statistics of one RRT-Connect search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RrtStats {
    pub iterations: usize,
    pub nodes: usize,
    pub elapsed_s: f64,
}

pub(crate) struct Rrt<'a> {
    pub world: &'a CollisionWorld,
    pub step: f64,
    pub resolution: f64,
    pub max_iterations: usize,
    pub max_time_s: f64,
    pub limits: Vec<(f64, f64)>,
}

impl Rrt<'_> {
    fn extend(
        &self,
        tree: &mut Tree,
        target: &[f64],
        s: &mut WorldScratch,
        buf: &mut Vec<f64>,
        newq: &mut Vec<f64>,
    ) -> Extend {
        let near = tree.nearest(target);
        let nq = tree.node(near);
        let d: f64 = nq
            .iter()
            .zip(target)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let reached = d <= self.step;
        newq.clear();
        if reached {
            newq.extend_from_slice(target);
        } else {
            let f = self.step / d;
            newq.extend(nq.iter().zip(target).map(|(a, b)| a + (b - a) * f));
        }
        let nq = tree.node(near).to_vec();
        if !self
            .world
            .motion_free(&nq, newq, self.resolution, Pairs::All, s, buf)
        {
            return Extend::Trapped;
        }
        let i = tree.push(newq, near as u32);
        if reached {
            Extend::Reached(i)
        } else {
            Extend::Advanced(i)
        }
    }

    /// A collision-free path of configurations from `start` to `goal`, or the statistics of
    /// the failed search.
    pub fn solve(
        &self,
        start: &[f64],
        goal: &[f64],
        rng: &mut Rng,
    ) -> Result<(Vec<Vec<f64>>, RrtStats), RrtStats> {
        let t0 = Instant::now();
        let dof = start.len();
        let mut s = self.world.scratch();
        let mut buf = Vec::with_capacity(dof);
        let mut newq = Vec::with_capacity(dof);
        let stats = |it: usize, a: &Tree, b: &Tree| RrtStats {
            iterations: it,
            nodes: a.len() + b.len(),
            elapsed_s: t0.elapsed().as_secs_f64(),
        };
        let mut ta = Tree::new(dof, start);
        let mut tb = Tree::new(dof, goal);
        // Direct connection first.
        if self
            .world
            .motion_free(start, goal, self.resolution, Pairs::All, &mut s, &mut buf)
        {
            return Ok((vec![start.to_vec(), goal.to_vec()], stats(0, &ta, &tb)));
        }
        let mut a_is_start = true;
        let mut qr = vec![0.0; dof];
        for it in 1..=self.max_iterations {
            if t0.elapsed().as_secs_f64() > self.max_time_s {
                return Err(stats(it, &ta, &tb));
            }
            for (v, &(lo, hi)) in qr.iter_mut().zip(&self.limits) {
                *v = rng.random_range(lo..=hi);
            }
            if let Extend::Advanced(ia) | Extend::Reached(ia) =
                self.extend(&mut ta, &qr, &mut s, &mut buf, &mut newq)
            {
                let target = ta.node(ia).to_vec();
                loop {
                    match self.extend(&mut tb, &target, &mut s, &mut buf, &mut newq) {
                        Extend::Advanced(_) => continue,
                        Extend::Trapped => break,
                        Extend::Reached(ib) => {
                            let mut pa = ta.path_to(ia);
                            let mut pb = tb.path_to(ib);
                            pb.reverse();
                            pb.remove(0); // the same configuration as pa's last
                            pa.extend(pb);
                            if !a_is_start {
                                pa.reverse();
                            }
                            return Ok((pa, stats(it, &ta, &tb)));
                        }
                    }
                }
            }
            std::mem::swap(&mut ta, &mut tb);
            a_is_start = !a_is_start;
        }
        Err(stats(self.max_iterations, &ta, &tb))
    }
}
