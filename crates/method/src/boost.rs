//! Gradient-boosted regression trees (the `trees` regressor's learner, [`crate::trees`]).
//!
//! Least-squares gradient boosting (Friedman 2001, "Greedy function approximation: a
//! gradient boosting machine", Algorithm 2, LS_Boost) of `M` shallow trees on a feature
//! vector `x` (for `trees`: the standardised IMU window, every observed channel at every lag):
//!
//! ```text
//! F_0(x) = mean(y);   for m = 1..M:  r_i = y_i - F_{m-1}(x_i),  T_m = tree fit to (x_i, r_i),
//!                     F_m(x) = F_{m-1}(x) + eta T_m(x)
//! ```
//!
//! Each tree is grown depth-first to `BOOST_MAX_DEPTH` on histograms of the features (each
//! feature cut at `BOOST_BINS - 1` training quantiles, as in LightGBM, Ke et al. 2017): a
//! node's split maximises the least-squares gain with an L2 penalty `lambda` on the leaf
//! values (Chen & Guestrin 2016, eq. 7 with unit hessians),
//! `G_L^2/(n_L + lambda) + G_R^2/(n_R + lambda) - G^2/(n + lambda)`, `G` the sum of residuals
//! and `n` the count on each side, a leaf holding at least `BOOST_MIN_LEAF` samples; a leaf's
//! value is `G / (n + lambda)`. No subsampling: the fit is deterministic.
//!
//! The settings are fixed constants, set before any measurement of them on walking-pipino
//! (scikit-learn's HistGradientBoostingRegressor defaults, with 100 rounds at 0.05 and depth
//! 5 instead of 31 leaves); docs/results-walking-pipino.md, "Boosted trees", says what was
//! measured with them and where (dev splits inside the training recordings).
//!
//! ```
//! use gaitcast_method::boost::{fit_boost, BoostConfig};
//! // y = 1 where x > 0.5, else 0: a step a linear model cannot fit, one tree can.
//! let x: Vec<Vec<f64>> = (0..400).map(|i| vec![i as f64 / 400.0]).collect();
//! let y: Vec<f64> = x.iter().map(|r| if r[0] > 0.5 { 1.0 } else { 0.0 }).collect();
//! let cfg = BoostConfig { rounds: 50, learning_rate: 0.3, ..BoostConfig::default() };
//! let b = fit_boost(&x, &y, &cfg).expect("fits");
//! assert!((b.predict(&[0.9]) - 1.0).abs() < 0.01 && b.predict(&[0.1]).abs() < 0.01);
//! ```

use serde::{Deserialize, Serialize};

/// Rounds (trees) per target.
pub const BOOST_ROUNDS: usize = 100;
/// Shrinkage `eta` of each tree.
pub const BOOST_LEARNING_RATE: f64 = 0.05;
/// Depth of each tree (at most `2^depth` leaves).
pub const BOOST_MAX_DEPTH: usize = 5;
/// Fewest training samples in a leaf.
pub const BOOST_MIN_LEAF: usize = 40;
/// L2 penalty on the leaf values (in samples).
pub const BOOST_L2: f64 = 1.0;
/// Histogram bins per feature (at most 256: bins are bytes).
pub const BOOST_BINS: usize = 64;

/// The boosting settings (the shipped ones are the constants above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoostConfig {
    pub rounds: usize,
    pub learning_rate: f64,
    pub max_depth: usize,
    pub min_leaf: usize,
    pub l2: f64,
    pub bins: usize,
}

impl Default for BoostConfig {
    fn default() -> Self {
        BoostConfig {
            rounds: BOOST_ROUNDS,
            learning_rate: BOOST_LEARNING_RATE,
            max_depth: BOOST_MAX_DEPTH,
            min_leaf: BOOST_MIN_LEAF,
            l2: BOOST_L2,
            bins: BOOST_BINS,
        }
    }
}

/// One tree, nodes in a flat array, root at 0. A node is a split when `feature[i] >= 0`
/// (go left when `x[feature] <= threshold`), else a leaf holding `value` (already
/// multiplied by the learning rate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    pub feature: Vec<i32>,
    pub threshold: Vec<f64>,
    pub left: Vec<u32>,
    pub right: Vec<u32>,
    pub value: Vec<f64>,
}

impl Tree {
    /// The tree's output for the feature vector `x`.
    pub fn predict(&self, x: &[f64]) -> f64 {
        let mut i = 0usize;
        loop {
            let Some(&f) = self.feature.get(i) else {
                return 0.0;
            };
            if f < 0 {
                return self.value[i];
            }
            let xv = x.get(f as usize).copied().unwrap_or(0.0);
            i = if xv <= self.threshold[i] {
                self.left[i]
            } else {
                self.right[i]
            } as usize;
        }
    }

    /// Whether every index points inside the tree, forward (no cycles), and every split's
    /// feature is below `n_features`.
    pub fn check(&self, n_features: usize) -> Result<(), String> {
        let n = self.feature.len();
        if n == 0
            || self.threshold.len() != n
            || self.left.len() != n
            || self.right.len() != n
            || self.value.len() != n
        {
            return Err(format!(
                "a tree's node arrays differ in length or are empty ({n} features)"
            ));
        }
        for i in 0..n {
            let f = self.feature[i];
            if f >= 0 {
                let (l, r) = (self.left[i] as usize, self.right[i] as usize);
                if f as usize >= n_features || l <= i || r <= i || l >= n || r >= n {
                    return Err(format!("a tree's node {i} points outside the tree"));
                }
            }
        }
        Ok(())
    }
}

/// A fitted ensemble: `F(x) = base + sum_m T_m(x)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boost {
    /// `F_0`: the mean of the training targets.
    pub base: f64,
    pub trees: Vec<Tree>,
}

impl Boost {
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.base + self.trees.iter().map(|t| t.predict(x)).sum::<f64>()
    }

    pub fn check(&self, n_features: usize) -> Result<(), String> {
        if !self.base.is_finite() {
            return Err("an ensemble's base value is not finite".into());
        }
        self.trees.iter().try_for_each(|t| t.check(n_features))
    }
}

/// Per feature, the ascending cut points (`bins - 1` quantiles of its finite values over the
/// training `rows` of `x`, duplicates removed): a value's bin is the number of cuts below it.
fn cut_points(x: &[Vec<f64>], rows: &[usize], n_features: usize, bins: usize) -> Vec<Vec<f64>> {
    (0..n_features)
        .map(|f| {
            let mut v: Vec<f64> = rows
                .iter()
                .map(|&i| x[i][f])
                .filter(|v| v.is_finite())
                .collect();
            v.sort_by(f64::total_cmp);
            let mut cuts: Vec<f64> = (1..bins)
                .filter_map(|q| v.get(q * v.len() / bins).copied())
                .collect();
            cuts.dedup();
            cuts
        })
        .collect()
}

fn bin_of(cuts: &[f64], v: f64) -> u8 {
    cuts.partition_point(|&c| c < v) as u8
}

/// Fits `cfg.rounds` trees to `(x, y)`; `x` is `[sample][feature]`, rows with a non-finite
/// `y` are left out. `None` when no row is usable or the rows differ in length.
pub fn fit_boost(x: &[Vec<f64>], y: &[f64], cfg: &BoostConfig) -> Option<Boost> {
    let n_features = x.first()?.len();
    let rows: Vec<usize> = (0..x.len().min(y.len()))
        .filter(|&i| y[i].is_finite() && x[i].len() == n_features)
        .collect();
    if rows.is_empty() || n_features == 0 || cfg.bins < 2 || cfg.bins > 256 {
        return None;
    }
    // the training rows are read in place (no copy of the features: the binned bytes are
    // what the trees are grown on)
    let cuts = cut_points(x, &rows, n_features, cfg.bins);
    // binned features, feature-major: binned[f][row]
    let binned: Vec<Vec<u8>> = (0..n_features)
        .map(|f| rows.iter().map(|&i| bin_of(&cuts[f], x[i][f])).collect())
        .collect();
    let base = rows.iter().map(|&i| y[i]).sum::<f64>() / rows.len() as f64;
    let mut resid: Vec<f64> = rows.iter().map(|&i| y[i] - base).collect();
    let mut trees = Vec::with_capacity(cfg.rounds);
    let mut idx: Vec<u32> = (0..rows.len() as u32).collect();
    for _ in 0..cfg.rounds {
        let mut b = TreeBuilder {
            binned: &binned,
            cuts: &cuts,
            resid: &resid,
            cfg,
            tree: Tree {
                feature: Vec::new(),
                threshold: Vec::new(),
                left: Vec::new(),
                right: Vec::new(),
                value: Vec::new(),
            },
            leaf_of: vec![0; rows.len()],
        };
        b.grow(&mut idx, 0, None);
        let TreeBuilder { tree, leaf_of, .. } = b;
        for (r, &leaf) in resid.iter_mut().zip(&leaf_of) {
            *r -= tree.value[leaf as usize];
        }
        trees.push(tree);
    }
    Some(Boost { base, trees })
}

/// Per feature and bin: the sum of the residuals and the count of a node's rows.
struct Hist {
    g: Vec<f64>,
    n: Vec<u32>,
}

impl Hist {
    fn minus(&self, other: &Hist) -> Hist {
        Hist {
            g: self.g.iter().zip(&other.g).map(|(a, b)| a - b).collect(),
            n: self.n.iter().zip(&other.n).map(|(a, b)| a - b).collect(),
        }
    }
}

struct TreeBuilder<'a> {
    binned: &'a [Vec<u8>],
    cuts: &'a [Vec<f64>],
    resid: &'a [f64],
    cfg: &'a BoostConfig,
    tree: Tree,
    /// The leaf each training row ends in (the update of the residuals).
    leaf_of: Vec<u32>,
}

impl TreeBuilder<'_> {
    fn push_node(&mut self) -> usize {
        self.tree.feature.push(-1);
        self.tree.threshold.push(0.0);
        self.tree.left.push(0);
        self.tree.right.push(0);
        self.tree.value.push(0.0);
        self.tree.feature.len() - 1
    }

    /// The histogram of the rows `idx`: per feature and bin the sum of the residuals and the
    /// count (`[feature * 256 + bin]`).
    fn histogram(&self, idx: &[u32]) -> Hist {
        let mut h = Hist {
            g: vec![0.0; self.binned.len() * 256],
            n: vec![0; self.binned.len() * 256],
        };
        for (f, col) in self.binned.iter().enumerate() {
            let (hg, hn) = (
                &mut h.g[f * 256..(f + 1) * 256],
                &mut h.n[f * 256..(f + 1) * 256],
            );
            for &i in idx {
                let b = col[i as usize] as usize;
                hg[b] += self.resid[i as usize];
                hn[b] += 1;
            }
        }
        h
    }

    /// Grows the subtree of the rows `idx` (reordered in place: left rows first) whose
    /// histogram is `hist` when the parent already derived it; returns its node index. A
    /// split scans only the smaller child and derives the larger one's histogram as the
    /// parent's minus the smaller's (LightGBM's histogram subtraction; the same sums up to
    /// rounding).
    fn grow(&mut self, idx: &mut [u32], depth: usize, hist: Option<Hist>) -> usize {
        let node = self.push_node();
        let g: f64 = idx.iter().map(|&i| self.resid[i as usize]).sum();
        let n = idx.len() as f64;
        let can_split = depth < self.cfg.max_depth && idx.len() >= 2 * self.cfg.min_leaf;
        let hist = if can_split {
            Some(hist.unwrap_or_else(|| self.histogram(idx)))
        } else {
            None
        };
        let split = hist.as_ref().and_then(|h| self.best_split(h, idx.len(), g));
        let Some((f, bin)) = split else {
            self.tree.value[node] = self.cfg.learning_rate * g / (n + self.cfg.l2);
            for &i in idx.iter() {
                self.leaf_of[i as usize] = node as u32;
            }
            return node;
        };
        let col = &self.binned[f];
        let mut k = 0;
        for j in 0..idx.len() {
            if col[idx[j] as usize] <= bin {
                idx.swap(j, k);
                k += 1;
            }
        }
        let (l_idx, r_idx) = idx.split_at_mut(k);
        self.tree.feature[node] = f as i32;
        self.tree.threshold[node] = self.cuts[f][bin as usize];
        let (l_hist, r_hist) = if depth + 1 < self.cfg.max_depth {
            let parent = hist.unwrap_or_else(|| self.histogram(l_idx));
            let small_is_left = l_idx.len() <= r_idx.len();
            let small = self.histogram(if small_is_left { l_idx } else { r_idx });
            let large = parent.minus(&small);
            if small_is_left {
                (Some(small), Some(large))
            } else {
                (Some(large), Some(small))
            }
        } else {
            (None, None)
        };
        let l = self.grow(l_idx, depth + 1, l_hist);
        let r = self.grow(r_idx, depth + 1, r_hist);
        self.tree.left[node] = l as u32;
        self.tree.right[node] = r as u32;
        node
    }

    /// The split `(feature, bin)` with the largest positive gain (rows with bin <= `bin` go
    /// left), each side with at least `min_leaf` rows.
    fn best_split(&self, hist: &Hist, rows: usize, g: f64) -> Option<(usize, u8)> {
        let lam = self.cfg.l2;
        let n = rows as f64;
        let parent = g * g / (n + lam);
        let min_leaf = self.cfg.min_leaf as f64;
        let mut best: Option<(f64, usize, u8)> = None;
        for f in 0..self.binned.len() {
            let n_bins = self.cuts[f].len() + 1;
            if n_bins < 2 {
                continue;
            }
            let hist_g = &hist.g[f * 256..f * 256 + n_bins];
            let hist_n = &hist.n[f * 256..f * 256 + n_bins];
            let (mut gl, mut nl) = (0.0, 0.0);
            // a split after the last bin sends everything left: not a split
            for b in 0..n_bins - 1 {
                gl += hist_g[b];
                nl += f64::from(hist_n[b]);
                let nr = n - nl;
                if nl < min_leaf {
                    continue;
                }
                if nr < min_leaf {
                    break;
                }
                let gr = g - gl;
                let gain = gl * gl / (nl + lam) + gr * gr / (nr + lam) - parent;
                if gain > 1e-12 && best.is_none_or(|(bg, _, _)| gain > bg) {
                    best = Some((gain, f, b as u8));
                }
            }
        }
        best.map(|(_, f, b)| (f, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| {
                let a = (i % 37) as f64 / 37.0 * 2.0 - 1.0;
                let b = (i % 23) as f64 / 23.0 * 2.0 - 1.0;
                vec![a, b]
            })
            .collect()
    }

    #[test]
    fn boosting_fits_an_interaction_a_linear_model_cannot() {
        // y = a * b: no linear term; the least-squares linear fit on this symmetric grid is
        // about 0, so its error is the target's own RMS.
        let x = grid(2000);
        let y: Vec<f64> = x.iter().map(|r| r[0] * r[1]).collect();
        let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
        let b = fit_boost(&x, &y, &BoostConfig::default()).expect("fits");
        let err = (x
            .iter()
            .zip(&y)
            .map(|(r, v)| (b.predict(r) - v).powi(2))
            .sum::<f64>()
            / y.len() as f64)
            .sqrt();
        assert!(err < 0.35 * rms, "boosted error {err} against RMS {rms}");
        b.check(2).expect("well formed");
    }

    #[test]
    fn each_round_does_not_raise_the_training_error() {
        // least-squares boosting with shrinkage in (0, 1]: every tree's leaf values are the
        // shrunken means of the residuals in the leaf, so the training SSE never rises.
        let x = grid(500);
        let y: Vec<f64> = x.iter().map(|r| (3.0 * r[0]).sin() + r[1].abs()).collect();
        let b = fit_boost(
            &x,
            &y,
            &BoostConfig {
                rounds: 30,
                ..BoostConfig::default()
            },
        )
        .expect("fits");
        let mut f = vec![b.base; y.len()];
        let mut last = f64::INFINITY;
        for t in &b.trees {
            for (fi, r) in f.iter_mut().zip(&x) {
                *fi += t.predict(r);
            }
            let sse: f64 = f.iter().zip(&y).map(|(a, b)| (a - b).powi(2)).sum();
            assert!(sse <= last + 1e-9, "{sse} > {last}");
            last = sse;
        }
    }

    #[test]
    fn leaves_hold_at_least_min_leaf_rows_and_nan_targets_are_left_out() {
        let x = grid(300);
        let mut y: Vec<f64> = x.iter().map(|r| r[0]).collect();
        y[0] = f64::NAN;
        let cfg = BoostConfig {
            rounds: 1,
            learning_rate: 1.0,
            min_leaf: 50,
            l2: 0.0,
            ..BoostConfig::default()
        };
        let b = fit_boost(&x, &y, &cfg).expect("fits");
        let t = &b.trees[0];
        let mut count = vec![0usize; t.feature.len()];
        for r in &x[1..] {
            let mut i = 0;
            while t.feature[i] >= 0 {
                i = if r[t.feature[i] as usize] <= t.threshold[i] {
                    t.left[i]
                } else {
                    t.right[i]
                } as usize;
            }
            count[i] += 1;
        }
        let leaves: Vec<usize> = (0..t.feature.len()).filter(|&i| t.feature[i] < 0).collect();
        assert!(leaves.len() > 1);
        assert!(leaves.iter().all(|&i| count[i] >= 50), "{count:?}");
        assert_eq!(leaves.iter().map(|&i| count[i]).sum::<usize>(), 299);
        assert!(b.predict(&[0.0, 0.0]).is_finite());
    }

    #[test]
    fn a_malformed_tree_is_refused() {
        let t = Tree {
            feature: vec![0, -1],
            threshold: vec![0.0, 0.0],
            left: vec![0, 0],
            right: vec![1, 0],
            value: vec![0.0, 1.0],
        };
        assert!(t.check(1).unwrap_err().contains("node 0"));
        let t2 = Tree {
            feature: vec![3, -1, -1],
            threshold: vec![0.0; 3],
            left: vec![1, 0, 0],
            right: vec![2, 0, 0],
            value: vec![0.0; 3],
        };
        assert!(t2.check(2).is_err());
        assert!(t2.check(4).is_ok());
    }
}
