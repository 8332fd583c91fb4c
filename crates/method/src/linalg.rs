//! Small dense linear algebra on row-major `Vec<f64>` matrices, sized for the filter:
//! state n <= a few hundred, observations m <= 16. Kept here so the per-sample update
//! allocates nothing and touches only what it must.
//!
//! The kernels the per-sample update uses are `#[inline(always)]`, so that inside
//! [`simd`] they are compiled (and auto-vectorised) for the instruction set found at run
//! time. They are written as plain loops with separate multiplies and adds (no fused
//! multiply-add), so every instruction set gives the same bits.

/// Runs `op` compiled for the widest instruction set this CPU has (on x86-64: AVX2 when
/// present, detected at run time by the `pulp` crate, else the SSE2 baseline; elsewhere,
/// wasm32 included, the target's baseline). `op`'s `with_simd` and what it calls must be
/// `#[inline(always)]` so that they are compiled into each instruction set's copy. The
/// arithmetic is the same on every path (Rust never fuses `a * b + c` on its own), so the
/// results are bit-identical.
#[inline(always)]
pub fn simd<Op: pulp::WithSimd>(op: Op) -> Op::Output {
    pulp::Arch::new().dispatch(op)
}

/// In-place lower Cholesky factor of the symmetric positive definite `m x m` matrix `a`
/// (row-major). Returns `false` if a pivot is not positive (the upper triangle is left as is).
#[inline(always)]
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
#[inline(always)]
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
#[inline(always)]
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
#[inline(always)]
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
#[inline(always)]
pub fn quad_form_block(a: &[f64], n: usize, off: usize, x: &[f64]) -> f64 {
    let k = x.len();
    let mut s = 0.0;
    for i in 0..k {
        let row = &a[(off + i) * n + off..(off + i) * n + off + k];
        s += x[i] * dot(row, x);
    }
    s
}

/// `x^T A x` for a symmetric `k x k` block of the `n x n` matrix `a` at `(off, off)` of
/// which only the upper triangle is read: `sum_i x_i (a_ii x_i + 2 sum_{k > i} a_ik x_k)`.
#[inline]
pub fn quad_form_block_upper(a: &[f64], n: usize, off: usize, x: &[f64]) -> f64 {
    let k = x.len();
    let mut s = 0.0;
    for i in 0..k {
        let row = &a[(off + i) * n + off + i..(off + i) * n + off + k];
        let off_diag = dot(&row[1..], &x[i + 1..]);
        s += x[i] * (row[0] * x[i] + 2.0 * off_diag);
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

/// Row blocks of [`sym_downdate`]: the rows of one block (about `T * n * 8` bytes) stay in L1
/// while the block's columns below it are written, one contiguous `T`-run per lower row.
const DOWNDATE_BLOCK: usize = 8;

/// The symmetric rank-`m` downdate `A <- A - W^T W` of the `n x n` row-major symmetric `a`,
/// with `w` the `m x n` row-major matrix (row `j` = the `j`-th column of `P L^-T` in the
/// Kalman update of [`crate::condition`], thesis 2.2.2: `Sigma+ = Sigma - P S^-1 P^T`,
/// `S = L L^T`). Element `(i, k)` becomes `a[i][k] - sum_j w[j][i] w[j][k]`, the terms
/// subtracted in pairs in order, `((a - (t_0 + t_1)) - (t_2 + t_3)) - ...` (an odd last
/// term alone): the same operations as the rank-2 passes this replaced, so the result is
/// bit-identical to them.
///
/// One pass per row over its upper part `k >= i`: the row is loaded and stored once for all
/// `m` terms (in groups of up to 8, held in registers), the loop over `k` reads `m`
/// contiguous rows of `w` and vectorises. Each upper element is computed once and copied
/// onto its mirror, so `a` stays exactly symmetric; the copies are made per block of
/// 8 rows while those rows are in cache. About `n^2 m / 2` multiply-adds.
///
/// Panics if `a` is shorter than `n * n` or `w` shorter than `m * n`.
pub fn sym_downdate(a: &mut [f64], n: usize, w: &[f64], m: usize) {
    sym_downdate_part(a, n, w, m, 0..n, n, true);
}

/// [`sym_downdate`] on part of `a`: rows `rows = lo..hi`, each row `i` on its columns
/// `i..col_end` (`hi <= col_end <= n`), and if `mirror`, the entries inside the square
/// `lo..hi` copied onto their lower triangle; nothing else is read or written (the columns
/// of `w` outside `lo..col_end` are not read either). Each entry gets exactly the
/// operations [`sym_downdate`] gives it, so a belief that keeps only some blocks of its
/// covariance, or only their upper triangle ([`crate::condition::Kept`]), gets
/// bit-identical values in them.
///
/// Panics if `a` is shorter than `n * n`, `w` shorter than `m * n`, or the ranges do not
/// fit (`hi > col_end` or `col_end > n`).
#[inline(always)]
pub fn sym_downdate_part(
    a: &mut [f64],
    n: usize,
    w: &[f64],
    m: usize,
    rows: std::ops::Range<usize>,
    col_end: usize,
    mirror: bool,
) {
    let (lo, hi) = (rows.start, rows.end);
    assert!(
        lo <= hi && hi <= col_end && col_end <= n,
        "sym_downdate_part: bad ranges"
    );
    let a = &mut a[..n * n];
    let w = &w[..m * n];
    let t = DOWNDATE_BLOCK;
    for bi in (lo..hi).step_by(t) {
        let be = (bi + t).min(hi);
        // the rows of the block, each term group in turn (per entry the groups' order)
        let mut j = 0;
        while j < m {
            let g = (m - j).min(8);
            downdate_rows_group(a, n, w, j, g, bi..be, None, col_end);
            j += g;
        }
        if !mirror {
            continue;
        }
        // mirror: the block's rows onto their columns (each row below the block, up to
        // `hi`, gets one contiguous run; inside the block, the part left of the diagonal)
        let (head, tail) = a.split_at_mut(be * n);
        for i in bi + 1..be {
            for k in bi..i {
                head[i * n + k] = head[k * n + i];
            }
        }
        let below = tail.chunks_exact_mut(n).take(hi - be);
        if be - bi == DOWNDATE_BLOCK {
            // a full block: its rows right of the block as fixed-count slices, one
            // fixed-length run written per row below
            let rows: [&[f64]; DOWNDATE_BLOCK] =
                std::array::from_fn(|q| &head[(bi + q) * n + be..(bi + q) * n + hi]);
            for (r, dst_row) in below.enumerate() {
                for (q, d) in dst_row[bi..be].iter_mut().enumerate() {
                    *d = rows[q][r];
                }
            }
        } else {
            let block = &head[bi * n..];
            for (r, dst_row) in below.enumerate() {
                let k = be + r;
                for (q, d) in dst_row[bi..be].iter_mut().enumerate() {
                    *d = block[q * n + k];
                }
            }
        }
    }
}

/// The downdate of [`sym_downdate`] on the rectangle `rows x cols` of `a`: entry `(i, k)`
/// becomes `a[i][k] - sum_j w[j][i] w[j][k]` with the terms subtracted in the same pairs
/// (bit-identical to what [`sym_downdate`] gives the entry). Inside a diagonal block this
/// computes both triangles: `w[j][i] w[j][k]` and `w[j][k] w[j][i]` are the same
/// product, so each lower entry gets exactly its upper twin's value (no mirror copy).
/// Rectangles all of whose rows have the same columns vectorise without ragged starts.
///
/// Panics if the ranges do not fit in `n`, a row is at or right of the last column
/// (`rows.end > cols.end`: row `i` reads `w[j][i]` from the columns' slice of `w`), or `w`
/// is shorter than `m * n`.
#[inline(always)]
pub fn downdate_rect(
    a: &mut [f64],
    n: usize,
    w: &[f64],
    m: usize,
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) {
    let a = &mut a[..n * n];
    let w = &w[..m * n];
    let mut j = 0;
    while j < m {
        let g = (m - j).min(8);
        downdate_rows_group(a, n, w, j, g, rows.clone(), Some(cols.start), cols.end);
        j += g;
    }
}

/// Calls `$m!(G; 0 1 .. G-1)` for the group size `$g` in 1..=8 (8 for more): a fixed-size
/// body per size, so the kernels' rows are arrays of known length.
macro_rules! by_group_size {
    ($g:expr, $m:ident) => {
        match $g {
            1 => $m!(1; 0),
            2 => $m!(2; 0 1),
            3 => $m!(3; 0 1 2),
            4 => $m!(4; 0 1 2 3),
            5 => $m!(5; 0 1 2 3 4),
            6 => $m!(6; 0 1 2 3 4 5),
            7 => $m!(7; 0 1 2 3 4 5 6),
            _ => $m!(8; 0 1 2 3 4 5 6 7),
        }
    };
}

/// Rows `rows` of `a`, row `i` on columns `col_start.unwrap_or(i)..col_end`:
/// `a[i][k] -= sum_{j in j0..j0+g} w[j][i] w[j][k]` (`g` in 1..=8). The group size is fixed
/// once for all rows and the `g` rows of `w` are sliced once, so a row costs little
/// beyond its entries.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn downdate_rows_group(
    a: &mut [f64],
    n: usize,
    w: &[f64],
    j0: usize,
    g: usize,
    rows: std::ops::Range<usize>,
    col_start: Option<usize>,
    col_end: usize,
) {
    macro_rules! group {
        ($g:literal; $($l:literal)+) => {{
            let wr: [&[f64]; $g] =
                std::array::from_fn(|l| &w[(j0 + l) * n..(j0 + l) * n + col_end]);
            for i in rows.clone() {
                let c0 = col_start.unwrap_or(i);
                // array literals, not `from_fn` (which the compiler left as a call per row)
                let coef = [$(wr[$l][i]),+];
                let cols = [$(&wr[$l][c0..]),+];
                downdate_row_fixed::<$g>(&mut a[i * n + c0..i * n + col_end], &coef, &cols);
            }
        }};
    }
    by_group_size!(g, group);
}

/// Calls `$m!(x0 0, x1 1, ...)` with the first `$g` term names and indices (all 8 for
/// more): the bodies below bind each term's row to its own local slice.
macro_rules! with_terms {
    ($g:expr, $m:ident) => {
        match $g {
            1 => $m!(x0 0),
            2 => $m!(x0 0, x1 1),
            3 => $m!(x0 0, x1 1, x2 2),
            4 => $m!(x0 0, x1 1, x2 2, x3 3),
            5 => $m!(x0 0, x1 1, x2 2, x3 3, x4 4),
            6 => $m!(x0 0, x1 1, x2 2, x3 3, x4 4, x5 5),
            7 => $m!(x0 0, x1 1, x2 2, x3 3, x4 4, x5 5, x6 6),
            _ => $m!(x0 0, x1 1, x2 2, x3 3, x4 4, x5 5, x6 6, x7 7),
        }
    };
}

/// `v -= c[l0] * x0[k] + c[l1] * x1[k]; v -= ...` over the listed terms in pairs, an odd
/// last one alone.
macro_rules! sub_pairs {
    ($v:ident, $c:ident, $k:ident;) => {};
    ($v:ident, $c:ident, $k:ident; $a:ident $la:literal) => {
        $v -= $c[$la] * $a[$k];
    };
    ($v:ident, $c:ident, $k:ident; $a:ident $la:literal, $b:ident $lb:literal $(, $x:ident $l:literal)*) => {
        $v -= $c[$la] * $a[$k] + $c[$lb] * $b[$k];
        sub_pairs!($v, $c, $k; $($x $l),*);
    };
}

/// `row[k] -= sum_l coef[l] cols[l][k]`: `G` terms per element, the row read and written
/// once; the terms are subtracted in pairs, `(c - (t0 + t1)) - (t2 + t3) - ...`. In the
/// Kalman downdate (thesis 2.2.2, `Sigma+ = Sigma - P S^-1 P^T`) `row` is a run of row `i`
/// of `Sigma` (length `len`), `cols` the same columns of `G` rows of `W = (P L^-T)^T`
/// (each of length `>= len`) and `coef[l] = W[l][i]`.
///
/// Each term's row is its own local slice of the row's length (not an element of an
/// array of slices): the compiler then knows every index is in bounds and vectorises the
/// whole row, leaving only its last `len % lanes` elements to scalar code (with the rows in
/// an array it kept a bounds check and ran the last full vector's worth one by one too).
#[inline(always)]
fn downdate_row_fixed<const G: usize>(row: &mut [f64], coef: &[f64; G], cols: &[&[f64]; G]) {
    let len = row.len();
    let (coef, cols): (&[f64], &[&[f64]]) = (coef, cols);
    macro_rules! body {
        ($($x:ident $l:literal),+) => {{
            let c = [$(coef[$l]),+];
            $(let $x = &cols[$l][..len];)+
            for k in 0..len {
                let mut t = row[k];
                sub_pairs!(t, c, k; $($x $l),+);
                row[k] = t;
            }
        }};
    }
    with_terms!(G, body)
}

/// `dst[k] += sum_b coef[b] src[b * n + k]` for `k < dst.len()` (`dst.len() <= n`): a sum of
/// scaled rows of the row-major `src`, in groups of up to 8 rows per pass over `dst`. Each
/// element gets its terms added one by one in the order `b = 0, 1, ...`, exactly as one
/// axpy per row would (same result), with `dst` loaded and stored once per group.
///
/// Panics if `src` has fewer than `coef.len()` rows of `n`.
#[inline(always)]
pub fn add_scaled_rows(dst: &mut [f64], coef: &[f64], src: &[f64], n: usize) {
    let len = dst.len();
    let mut b = 0;
    while b < coef.len() {
        let g = (coef.len() - b).min(8);
        macro_rules! group {
            ($g:literal; $($l:literal)+) => {{
                let c = [$(coef[b + $l]),+];
                let rows: [&[f64]; $g] =
                    std::array::from_fn(|l| &src[(b + l) * n..(b + l) * n + len]);
                axpy_fixed::<$g>(dst, &c, &rows);
            }};
        }
        by_group_size!(g, group);
        b += g;
    }
}

/// `dst[k] = (((dst[k] + c[0] rows[0][k]) + c[1] rows[1][k]) + ...)` for `k < dst.len()`
/// (each of the `G` rows of length `>= dst.len()`), each row a local slice as in
/// [`downdate_row_fixed`]; in the update, one column of `P = Sigma H^T` from `G` rows of a
/// DOF block of `Sigma` (thesis 2.2.2).
#[inline(always)]
fn axpy_fixed<const G: usize>(dst: &mut [f64], coef: &[f64; G], rows: &[&[f64]; G]) {
    let len = dst.len();
    let (coef, rows): (&[f64], &[&[f64]]) = (coef, rows);
    macro_rules! body {
        ($($x:ident $l:literal),+) => {{
            let c = [$(coef[$l]),+];
            $(let $x = &rows[$l][..len];)+
            for k in 0..len {
                let mut t = dst[k];
                $(t += c[$l] * $x[k];)+
                dst[k] = t;
            }
        }};
    }
    with_terms!(G, body)
}
