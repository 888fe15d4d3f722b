//! In-place LU factorisations on a column-major buffer (the storage of an `nalgebra::DMatrix`),
//! so that Newton iterations allocate nothing.
//!
//! * [`Symbolic`] + [`factor_static`]/[`solve_static`]: the fast path. The elimination pattern
//!   (with fill-in) of the Jacobian for one set of bus roles is computed once, for a fill-reducing
//!   bus order; the numeric factorisation then touches only those entries, pivoting on the
//!   diagonal. It gives up (returns `false`) when a pivot is small relative to its column
//!   (threshold 1e-3), and the caller falls back to:
//! * [`factor`]/[`solve`]: dense LU with partial pivoting (nalgebra's own `LU::new` takes the
//!   matrix by value and allocates its permutation on every call; this kernel works on the
//!   top-left `n × n` block of a preallocated `ld × ld` matrix).

/// Factors the top-left `n × n` block of the column-major matrix `a` (leading dimension `ld`) as
/// `P·A = L·U` in place (unit lower `L` below the diagonal, `U` on and above it). `perm[k]` is the
/// row swapped with row `k` at step `k`. Returns `false` if a pivot is zero or not finite.
pub(crate) fn factor(a: &mut [f64], ld: usize, n: usize, perm: &mut [usize]) -> bool {
    debug_assert!(a.len() >= ld * n && n <= ld && perm.len() >= n);
    for k in 0..n {
        // Pivot search in column k, rows k..n.
        let colk = &a[k * ld..k * ld + n];
        let mut p = k;
        let mut best = colk[k].abs();
        for (r, v) in colk.iter().enumerate().skip(k + 1) {
            let m = v.abs();
            if m > best {
                best = m;
                p = r;
            }
        }
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        perm[k] = p;
        if p != k {
            for c in 0..n {
                a.swap(c * ld + k, c * ld + p);
            }
        }
        let (left, right) = a.split_at_mut((k + 1) * ld);
        let colk = &mut left[k * ld..k * ld + n];
        let inv = 1.0 / colk[k];
        for v in &mut colk[k + 1..n] {
            *v *= inv;
        }
        let lk = &colk[k + 1..n];
        for j in k + 1..n {
            let colj = &mut right[(j - k - 1) * ld..(j - k - 1) * ld + n];
            let u = colj[k];
            if u != 0.0 {
                for (x, l) in colj[k + 1..n].iter_mut().zip(lk) {
                    *x -= l * u;
                }
            }
        }
    }
    true
}

/// Solves `A·x = b` in place (`b` becomes `x`) with the factors from [`factor`].
pub(crate) fn solve(a: &[f64], ld: usize, n: usize, perm: &[usize], b: &mut [f64]) {
    let b = &mut b[..n];
    for (k, &p) in perm[..n].iter().enumerate() {
        b.swap(k, p);
    }
    // Forward substitution with unit L (column oriented).
    for k in 0..n {
        let bk = b[k];
        if bk != 0.0 {
            let col = &a[k * ld + k + 1..k * ld + n];
            for (x, l) in b[k + 1..].iter_mut().zip(col) {
                *x -= l * bk;
            }
        }
    }
    // Back substitution with U (column oriented).
    for k in (0..n).rev() {
        let xk = b[k] / a[k * ld + k];
        b[k] = xk;
        if xk != 0.0 {
            let col = &a[k * ld..k * ld + k];
            for (x, u) in b[..k].iter_mut().zip(col) {
                *x -= u * xk;
            }
        }
    }
}

/// Relative pivot threshold of the static-pivot factorisation.
const PIVOT_THRESHOLD: f64 = 1e-3;

/// Sparse LU "program" for one matrix structure: the pattern with fill-in (no pivoting) is laid
/// out in a compact value array, and every numeric step is a precomputed position in it.
#[derive(Debug, Clone)]
pub(crate) struct Symbolic {
    /// Dimension.
    pub(crate) n: usize,
    /// Number of stored entries (pattern plus fill-in). Value arrays need `nnz + 1` slots: the
    /// last is a scratch slot ([`Symbolic::sink`]) for writes that must be discarded.
    pub(crate) nnz: usize,
    /// Position of entry (r, c), or `sink` outside the pattern; row-major `n × n`.
    pos: Vec<u32>,
    /// Row and column of each stored entry (to expand to dense).
    rc: Vec<(u32, u32)>,
    /// Position of each diagonal entry.
    diag: Vec<u32>,
    /// Column k of L (below the diagonal): positions and rows, `l_ptr[k]..l_ptr[k + 1]`.
    l_ptr: Vec<u32>,
    l_pos: Vec<u32>,
    l_row: Vec<u32>,
    /// Row k of U (right of the diagonal): positions and columns, `u_ptr[k]..u_ptr[k + 1]`.
    u_ptr: Vec<u32>,
    u_pos: Vec<u32>,
    u_col: Vec<u32>,
    /// For each k, each U entry (k, c) and each L row r of column k in order: position of (r, c).
    upd: Vec<u32>,
}

impl Symbolic {
    /// Symbolic elimination of the `n × n` pattern `pat` (row-major, `pat[r * n + c]`).
    pub(crate) fn new(n: usize, mut pat: Vec<bool>) -> Symbolic {
        for k in 0..n {
            pat[k * n + k] = true;
        }
        // Fill-in.
        for k in 0..n {
            for r in k + 1..n {
                if pat[r * n + k] {
                    for c in k + 1..n {
                        if pat[k * n + c] {
                            pat[r * n + c] = true;
                        }
                    }
                }
            }
        }
        let nnz = pat.iter().filter(|p| **p).count();
        let sink = nnz as u32;
        let mut pos = vec![sink; n * n];
        let mut rc = Vec::with_capacity(nnz);
        for r in 0..n {
            for c in 0..n {
                if pat[r * n + c] {
                    pos[r * n + c] = rc.len() as u32;
                    rc.push((r as u32, c as u32));
                }
            }
        }
        let diag = (0..n).map(|k| pos[k * n + k]).collect();
        let (mut l_ptr, mut l_pos, mut l_row) = (vec![0u32], Vec::new(), Vec::new());
        let (mut u_ptr, mut u_pos, mut u_col) = (vec![0u32], Vec::new(), Vec::new());
        let mut upd = Vec::new();
        for k in 0..n {
            let rows: Vec<usize> = (k + 1..n).filter(|&r| pat[r * n + k]).collect();
            let cols: Vec<usize> = (k + 1..n).filter(|&c| pat[k * n + c]).collect();
            for &r in &rows {
                l_pos.push(pos[r * n + k]);
                l_row.push(r as u32);
            }
            l_ptr.push(l_pos.len() as u32);
            for &c in &cols {
                u_pos.push(pos[k * n + c]);
                u_col.push(c as u32);
                for &r in &rows {
                    upd.push(pos[r * n + c]);
                }
            }
            u_ptr.push(u_pos.len() as u32);
        }
        Symbolic {
            n,
            nnz,
            pos,
            rc,
            diag,
            l_ptr,
            l_pos,
            l_row,
            u_ptr,
            u_pos,
            u_col,
            upd,
        }
    }

    /// Position of entry (r, c) in a value array (the sink slot outside the pattern).
    pub(crate) fn position(&self, r: usize, c: usize) -> u32 {
        self.pos[r * self.n + c]
    }

    /// The scratch slot.
    pub(crate) fn sink(&self) -> u32 {
        self.nnz as u32
    }

    /// Writes the stored entries of `vals` into the top-left block of the column-major dense
    /// matrix `a` (leading dimension `ld`), zeroing the rest of the block.
    pub(crate) fn to_dense(&self, vals: &[f64], a: &mut [f64], ld: usize) {
        for c in 0..self.n {
            a[c * ld..c * ld + self.n].fill(0.0);
        }
        for (&(r, c), v) in self.rc.iter().zip(vals) {
            a[c as usize * ld + r as usize] = *v;
        }
    }

    /// Multiply-adds of one numeric factorisation.
    #[cfg(test)]
    pub(crate) fn flops(&self) -> usize {
        self.upd.len()
    }
}

/// Factors `A = L·U` in place in the value array `v` (laid out by `sym`), pivoting on the
/// diagonal. Returns `false` (values partly overwritten) when a pivot is zero, not finite, or
/// below 1e-3 times the largest entry under it.
pub(crate) fn factor_static(v: &mut [f64], sym: &Symbolic) -> bool {
    let mut t = 0;
    for k in 0..sym.n {
        let lp = &sym.l_pos[sym.l_ptr[k] as usize..sym.l_ptr[k + 1] as usize];
        let piv = v[sym.diag[k] as usize];
        if !(piv.is_finite() && piv != 0.0) {
            return false;
        }
        // Scale column k by the pivot, tracking the largest multiplier: |l| > 1/threshold means a
        // pivot below the threshold relative to its column. (A NaN entry is not caught here; it
        // makes the Newton step NaN, which the caller reports as non-convergence.)
        let inv = 1.0 / piv;
        let mut max_l: f64 = 0.0;
        for &p in lp {
            let l = v[p as usize] * inv;
            v[p as usize] = l;
            max_l = max_l.max(l.abs());
        }
        let ok = max_l <= 1.0 / PIVOT_THRESHOLD;
        if !ok {
            return false;
        }
        for &up in &sym.u_pos[sym.u_ptr[k] as usize..sym.u_ptr[k + 1] as usize] {
            let u = v[up as usize];
            let targets = &sym.upd[t..t + lp.len()];
            t += lp.len();
            if u != 0.0 {
                for (&tp, &l) in targets.iter().zip(lp) {
                    v[tp as usize] -= v[l as usize] * u;
                }
            }
        }
    }
    true
}

/// Solves `A·x = b` in place with the factors from [`factor_static`].
pub(crate) fn solve_static(v: &[f64], sym: &Symbolic, b: &mut [f64]) {
    let n = sym.n;
    for k in 0..n {
        let bk = b[k];
        if bk != 0.0 {
            let range = sym.l_ptr[k] as usize..sym.l_ptr[k + 1] as usize;
            for (&p, &r) in sym.l_pos[range.clone()].iter().zip(&sym.l_row[range]) {
                b[r as usize] -= v[p as usize] * bk;
            }
        }
    }
    for k in (0..n).rev() {
        let range = sym.u_ptr[k] as usize..sym.u_ptr[k + 1] as usize;
        let mut s = b[k];
        for (&p, &c) in sym.u_pos[range.clone()].iter().zip(&sym.u_col[range]) {
            s -= v[p as usize] * b[c as usize];
        }
        b[k] = s / v[sym.diag[k] as usize];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_pivots_solve_a_sparse_system_and_refuse_a_bad_pivot() {
        // Arrow matrix: dense last row/column, fill-free in this order.
        let n = 4;
        let ld = 5;
        let rows: [[f64; 4]; 4] = [
            [4.0, 0.0, 0.0, 1.0],
            [0.0, 5.0, 0.0, 2.0],
            [0.0, 0.0, 6.0, 1.0],
            [1.0, 2.0, 3.0, 9.0],
        ];
        let pat: Vec<bool> = rows.iter().flatten().map(|v| *v != 0.0).collect();
        let sym = Symbolic::new(n, pat.clone());
        assert_eq!(sym.flops(), 3);
        assert_eq!(sym.nnz, 10);
        let mut a = vec![0.0; sym.nnz + 1];
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let p = sym.position(r, c);
                if *v != 0.0 {
                    assert_ne!(p, sym.sink());
                }
                a[p as usize] = *v;
            }
        }
        let mut dense = vec![0.0; ld * ld];
        sym.to_dense(&a, &mut dense, ld);
        assert_eq!(dense[ld + 3], 2.0, "entry (3, 1)");
        let x_true = [1.0, -2.0, 0.5, 3.0];
        let mut b: Vec<f64> = rows
            .iter()
            .map(|row| row.iter().zip(&x_true).map(|(a, x)| a * x).sum())
            .collect();
        let a0 = a.clone();
        assert!(factor_static(&mut a, &sym));
        solve_static(&a, &sym, &mut b);
        for (x, t) in b.iter().zip(&x_true) {
            assert!((x - t).abs() < 1e-14, "{x} vs {t}");
        }
        // A tiny leading pivot is refused.
        let mut bad = a0;
        bad[0] = 1e-9;
        assert!(!factor_static(&mut bad, &sym));
    }

    #[test]
    fn symbolic_records_fill_in() {
        // Dense first row and column: eliminating column 0 fills everything.
        let n = 3;
        let pat = vec![true, true, true, true, true, false, true, false, true];
        let sym = Symbolic::new(n, pat);
        assert_eq!(sym.flops(), 4 + 1);
    }

    #[test]
    fn solves_a_pivoting_system() {
        // Needs a row swap at step 0 (zero leading entry).
        let n = 3;
        let ld = 4;
        let rows = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 5.0]];
        let mut a = vec![0.0; ld * ld];
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                a[c * ld + r] = *v;
            }
        }
        let x_true = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = rows
            .iter()
            .map(|row| row.iter().zip(&x_true).map(|(a, x)| a * x).sum())
            .collect();
        let mut perm = [0; 3];
        assert!(factor(&mut a, ld, n, &mut perm));
        solve(&a, ld, n, &perm, &mut b);
        for (x, t) in b.iter().zip(&x_true) {
            assert!((x - t).abs() < 1e-14, "{x} vs {t}");
        }
    }

    #[test]
    fn reports_singular() {
        let ld = 2;
        let mut a = vec![1.0, 2.0, 2.0, 4.0];
        let mut perm = [0; 2];
        assert!(!factor(&mut a, ld, 2, &mut perm));
    }
}
