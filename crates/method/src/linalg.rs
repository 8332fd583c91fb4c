//! Small dense linear algebra on row-major `Vec<f64>` matrices, sized for the filter:
//! state n <= a few hundred, observations m <= 16. Kept here so the per-sample update
//! allocates nothing and touches only what it must.

/// In-place lower Cholesky factor of the symmetric positive definite `m x m` matrix `a`
/// (row-major). Returns `false` if a pivot is not positive (the upper triangle is left as is).
pub fn cholesky_in_place(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = a[j * m + j];
        for k in 0..j {
            d -= a[j * m + k] * a[j * m + k];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let ljj = d.sqrt();
        a[j * m + j] = ljj;
        for i in (j + 1)..m {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= a[i * m + k] * a[j * m + k];
            }
            a[i * m + j] = s / ljj;
        }
    }
    true
}

/// Solves `L x = b` in place for lower-triangular `L` (`m x m`, row-major).
pub fn forward_subst(l: &[f64], m: usize, b: &mut [f64]) {
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * m + k] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
}

/// Solves `L^T x = b` in place for lower-triangular `L`.
pub fn backward_subst_t(l: &[f64], m: usize, b: &mut [f64]) {
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in (i + 1)..m {
            s -= l[k * m + i] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
}

/// Solves the SPD system `A x = b` (`A` is `m x m`, copied). `None` if `A` is not SPD.
pub fn spd_solve(a: &[f64], m: usize, b: &[f64]) -> Option<Vec<f64>> {
    let mut l = a.to_vec();
    if !cholesky_in_place(&mut l, m) {
        return None;
    }
    let mut x = b.to_vec();
    forward_subst(&l, m, &mut x);
    backward_subst_t(&l, m, &mut x);
    Some(x)
}

/// Cholesky factor with a growing diagonal jitter until it succeeds (for covariances that are
/// PSD but rank deficient). Returns the factor and the jitter used.
pub fn cholesky_jittered(a: &[f64], m: usize) -> Option<(Vec<f64>, f64)> {
    let mean_diag = (0..m).map(|i| a[i * m + i].abs()).sum::<f64>() / m.max(1) as f64;
    let mut jitter = 0.0;
    for _ in 0..12 {
        let mut l = a.to_vec();
        for i in 0..m {
            l[i * m + i] += jitter;
        }
        if cholesky_in_place(&mut l, m) {
            for i in 0..m {
                for j in (i + 1)..m {
                    l[i * m + j] = 0.0;
                }
            }
            return Some((l, jitter));
        }
        jitter = if jitter == 0.0 {
            1e-10 * mean_diag.max(1e-300)
        } else {
            jitter * 10.0
        };
    }
    None
}

/// Dot product over the common length, with four partial sums (so the compiler can keep
/// them in vector lanes instead of one sequential chain of additions).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Copies the upper triangle of the `n x n` row-major `a` onto its lower triangle, in
/// 8 x 8 tiles so that the transposed reads stay in cache.
pub fn mirror_upper(a: &mut [f64], n: usize) {
    const T: usize = 8;
    for bi in (0..n).step_by(T) {
        for bk in (0..=bi).step_by(T) {
            for i in bi..(bi + T).min(n) {
                for k in bk..(bk + T).min(i) {
                    a[i * n + k] = a[k * n + i];
                }
            }
        }
    }
}

/// `x^T A x` for a symmetric `k x k` block of the `n x n` matrix `a` starting at `(off, off)`.
#[inline]
pub fn quad_form_block(a: &[f64], n: usize, off: usize, x: &[f64]) -> f64 {
    let k = x.len();
    let mut s = 0.0;
    for i in 0..k {
        let row = &a[(off + i) * n + off..(off + i) * n + off + k];
        s += x[i] * dot(row, x);
    }
    s
}

/// Symmetrises `a` (`n x n`) in place by averaging with its transpose.
pub fn symmetrize(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in (i + 1)..n {
            let v = 0.5 * (a[i * n + j] + a[j * n + i]);
            a[i * n + j] = v;
            a[j * n + i] = v;
        }
    }
}
