//! The fixed sparsity structure of a problem and the index maps that assemble, per iteration,
//! the gradient and the Newton matrix without any searching:
//! ```text
//! ∇m = c + Jᵀw,            H = Jᵀ diag(κ) J + S,
//! ```
//! where `w_k = φ'_k(f_k)` and `κ_k = φ''_k(f_k)` are the first and second derivatives of the
//! merit's term for row `k` of `f = (r, h, g)`, and `S` holds the problem's optional exact
//! second-order terms `Σ_k w_k ∇²f_k`. Row `k` with nonzero columns `c_1 < … < c_m`
//! contributes `κ_k J_{k c_p} J_{k c_q}` to the upper-triangle entry `(c_p, c_q)`, `p ≤ q`;
//! the slot of every such pair in the [`UpperPattern`] is computed once, here.

use super::linalg::UpperPattern;
use super::{Dims, NlpError, Problem};

/// The structure of one problem: Jacobian entries by row, the Newton-matrix pattern and the
/// slot maps into it.
#[derive(Debug, Clone)]
pub(crate) struct Structure {
    dims: Dims,
    /// `row_entries[row_ptr[k]..row_ptr[k+1]]`: the structure entries of row `k`, by column,
    /// and `row_cols[..]` the same positions' columns (kept beside them: the gradient reads
    /// both for every entry of every active row).
    row_ptr: Vec<usize>,
    row_entries: Vec<usize>,
    row_cols: Vec<usize>,
    /// `residual_entries[residual_ptr[i]..residual_ptr[i+1]]`: the `(row, entry)` of column
    /// `i`'s residual entries, by increasing row: the gradient sums a column's residual terms
    /// in one running sum (all residual rows are in every gradient) instead of adding each
    /// row's terms to memory.
    residual_ptr: Vec<usize>,
    residual_entries: Vec<(usize, usize)>,
    /// `pair_slot[pair_ptr[k]..pair_ptr[k+1]]`: the Newton-matrix slot of every pair
    /// `(p, q)`, `p ≤ q`, of row `k`'s entries, in the order `p = 0.., q = p..`.
    pair_ptr: Vec<usize>,
    pair_slot: Vec<usize>,
    /// Newton-matrix slot of every declared Hessian entry.
    hess_slot: Vec<usize>,
    /// The largest number of entries in one row.
    max_row_len: usize,
    pattern: UpperPattern,
    /// Per row: a residual whose Jacobian entries are all constant
    /// ([`Structure::fix_constant_rows`]); its Gauss-Newton term is in `h_constant`.
    constant_residual: Vec<bool>,
    /// The other residual rows, increasing.
    varying_residuals: Vec<usize>,
    /// `Σ 2 J_kᵀ J_k` over the constant residual rows (a residual's `κ` is always 2), in
    /// pattern order.
    h_constant: Vec<f64>,
}

impl Structure {
    /// Reads and checks the structure of `problem`.
    ///
    /// # Errors
    /// An out-of-range or duplicate Jacobian entry, an out-of-range Hessian entry, or a
    /// problem without variables.
    pub(crate) fn new<P: Problem + ?Sized>(problem: &P) -> Result<Self, NlpError> {
        let dims = problem.dims();
        let (n, rows) = (dims.vars, dims.rows());
        if n == 0 {
            return Err(NlpError::NoVariables);
        }
        let jac = problem.jacobian_structure();
        for (index, &(row, col)) in jac.iter().enumerate() {
            if row >= rows || col >= n {
                return Err(NlpError::JacobianEntryOutOfRange { index, row, col, rows, cols: n });
            }
        }
        let hess = problem.hessian_structure();
        for (index, &(row, col)) in hess.iter().enumerate() {
            if row >= n || col >= n {
                return Err(NlpError::HessianEntryOutOfRange { index, row, col, n });
            }
        }
        let jac_row: Vec<usize> = jac.iter().map(|e| e.0).collect();
        let jac_col: Vec<usize> = jac.iter().map(|e| e.1).collect();

        // Group entries by row (counting sort), then sort each row by column.
        let mut row_ptr = vec![0; rows + 1];
        for &r in &jac_row {
            row_ptr[r + 1] += 1;
        }
        for k in 0..rows {
            row_ptr[k + 1] += row_ptr[k];
        }
        let mut fill = row_ptr.clone();
        let mut row_entries = vec![0; jac.len()];
        for (e, &r) in jac_row.iter().enumerate() {
            row_entries[fill[r]] = e;
            fill[r] += 1;
        }
        for k in 0..rows {
            let entries = &mut row_entries[row_ptr[k]..row_ptr[k + 1]];
            entries.sort_unstable_by_key(|&e| jac_col[e]);
            if let Some(w) = entries.windows(2).find(|w| jac_col[w[0]] == jac_col[w[1]]) {
                return Err(NlpError::DuplicateJacobianEntry { row: k, col: jac_col[w[0]] });
            }
        }

        // The pattern: all pairs within each row, the declared Hessian entries, the diagonal.
        let mut entries = Vec::new();
        for k in 0..rows {
            let cols = &row_entries[row_ptr[k]..row_ptr[k + 1]];
            for (p, &ep) in cols.iter().enumerate() {
                for &eq in &cols[p..] {
                    entries.push((jac_col[ep], jac_col[eq]));
                }
            }
        }
        entries.extend_from_slice(&hess);
        let pattern = UpperPattern::new(n, &mut entries);

        let mut pair_ptr = Vec::with_capacity(rows + 1);
        let mut pair_slot = Vec::new();
        pair_ptr.push(0);
        for k in 0..rows {
            let cols = &row_entries[row_ptr[k]..row_ptr[k + 1]];
            for (p, &ep) in cols.iter().enumerate() {
                for &eq in &cols[p..] {
                    pair_slot.push(slot_of(&pattern, jac_col[ep], jac_col[eq])?);
                }
            }
            pair_ptr.push(pair_slot.len());
        }
        let hess_slot = hess.iter().map(|&(a, b)| slot_of(&pattern, a, b)).collect::<Result<Vec<_>, _>>()?;
        let max_row_len = row_ptr.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
        let row_cols = row_entries.iter().map(|&e| jac_col[e]).collect();
        // The residual entries by column (a stable counting sort keeps their rows in order).
        let residual_end = row_ptr[dims.residuals];
        let mut residual_ptr = vec![0; n + 1];
        for &e in &row_entries[..residual_end] {
            residual_ptr[jac_col[e] + 1] += 1;
        }
        for i in 0..n {
            residual_ptr[i + 1] += residual_ptr[i];
        }
        let mut fill = residual_ptr.clone();
        let mut residual_entries = vec![(0, 0); residual_end];
        for k in 0..dims.residuals {
            for &e in &row_entries[row_ptr[k]..row_ptr[k + 1]] {
                residual_entries[fill[jac_col[e]]] = (k, e);
                fill[jac_col[e]] += 1;
            }
        }
        let (constant_residual, h_constant) = (vec![false; rows], vec![0.0; pattern.nnz()]);
        Ok(Self {
            dims,
            row_ptr,
            row_entries,
            row_cols,
            residual_ptr,
            residual_entries,
            pair_ptr,
            pair_slot,
            hess_slot,
            max_row_len,
            pattern,
            constant_residual,
            varying_residuals: (0..dims.residuals).collect(),
            h_constant,
        })
    }

    /// Takes the Jacobian entries from `varying` on as constant, with the values `jac` holds
    /// there: the Gauss-Newton term of every residual row with only such entries is summed
    /// once, here, and [`Structure::gauss_newton`] starts from it.
    pub(crate) fn fix_constant_rows(&mut self, varying: usize, jac: &[f64]) {
        self.h_constant.fill(0.0);
        self.varying_residuals.clear();
        for k in 0..self.dims.residuals {
            let entries = &self.row_entries[self.row_ptr[k]..self.row_ptr[k + 1]];
            self.constant_residual[k] = entries.iter().all(|&e| e >= varying);
            if self.constant_residual[k] {
                let mut h = std::mem::take(&mut self.h_constant);
                self.add_row_outer(k, 2.0, jac, &mut h);
                self.h_constant = h;
            } else {
                self.varying_residuals.push(k);
            }
        }
    }

    /// The problem sizes this structure was built for.
    pub(crate) fn dims(&self) -> Dims {
        self.dims
    }

    /// Number of Jacobian structure entries.
    pub(crate) fn jacobian_nnz(&self) -> usize {
        self.row_entries.len()
    }

    /// Number of declared Hessian entries.
    pub(crate) fn hessian_nnz(&self) -> usize {
        self.hess_slot.len()
    }

    /// The Newton-matrix pattern.
    pub(crate) fn pattern(&self) -> &UpperPattern {
        &self.pattern
    }

    /// `grad = c + Jᵀ w`: the residual rows by column (each column's terms in one running
    /// sum), then the other rows by row, skipping those with `w_k = 0` (inactive inequalities,
    /// often most of a problem's Jacobian entries, e.g. the short path's speed and acceleration
    /// limits). Every entry's terms are added in row order.
    pub(crate) fn gradient(&self, c: &[f64], w: &[f64], jac: &[f64], grad: &mut [f64]) {
        // The residual rows, by column; the sums run in row order, as adding row by row would.
        let columns = self.residual_ptr.windows(2);
        for ((g, &c), column) in grad.iter_mut().zip(c).zip(columns) {
            let entries = &self.residual_entries[column[0]..column[1]];
            *g = entries.iter().fold(c, |g, &(k, e)| g + w[k] * jac[e]);
        }
        let r = self.dims.residuals;
        for_nonzero_rows(&w[r..], |k, wk| self.add_row(r + k, wk, jac, grad));
    }

    /// `grad += w J_kᵀ`: row `k`'s term of [`Structure::gradient`].
    pub(crate) fn add_row(&self, k: usize, w: f64, jac: &[f64], grad: &mut [f64]) {
        let range = self.row_ptr[k]..self.row_ptr[k + 1];
        for (&e, &col) in self.row_entries[range.clone()].iter().zip(&self.row_cols[range]) {
            grad[col] += w * jac[e];
        }
    }

    /// `J_k · v`: row `k` of the Jacobian times `v`.
    pub(crate) fn row_times(&self, k: usize, jac: &[f64], v: &[f64]) -> f64 {
        let range = self.row_ptr[k]..self.row_ptr[k + 1];
        self.row_entries[range.clone()].iter().zip(&self.row_cols[range]).map(|(&e, &col)| jac[e] * v[col]).sum()
    }

    /// `h = Jᵀ diag(κ) J` in pattern order: the constant residual rows' sum, then the other
    /// residual rows (`κ = 2`), then every constraint row with `κ_k ≠ 0`, in row order.
    pub(crate) fn gauss_newton(&self, kappa: &[f64], jac: &[f64], h: &mut [f64]) {
        h.copy_from_slice(&self.h_constant);
        for &k in &self.varying_residuals {
            self.add_row_outer(k, kappa[k], jac, h);
        }
        let r = self.dims.residuals;
        for_nonzero_rows(&kappa[r..], |k, kk| self.add_row_outer(r + k, kk, jac, h));
    }

    /// `h += κ J_kᵀ J_k` in pattern order: row `k`'s term of [`Structure::gauss_newton`].
    pub(crate) fn add_row_outer(&self, k: usize, kappa: f64, jac: &[f64], h: &mut [f64]) {
        let entries = &self.row_entries[self.row_ptr[k]..self.row_ptr[k + 1]];
        // The slots of the pairs (p, p..) follow one another: m − p of them.
        let mut slots = &self.pair_slot[self.pair_ptr[k]..self.pair_ptr[k + 1]];
        for (p, &ep) in entries.iter().enumerate() {
            let a = kappa * jac[ep];
            let Some((row_slots, rest)) = slots.split_at_checked(entries.len() - p) else { break };
            for (&s, &eq) in row_slots.iter().zip(&entries[p..]) {
                h[s] += a * jac[eq];
            }
            slots = rest;
        }
    }

    /// `k += S`: adds the declared Hessian values `so` into the pattern values `k`.
    pub(crate) fn add_second_order(&self, so: &[f64], k: &mut [f64]) {
        for (&s, &v) in self.hess_slot.iter().zip(so) {
            k[s] += v;
        }
    }
}

/// Per-row secant approximations `B_k ≈ ∇²f_k` ([`Settings::secant`](super::Settings::secant)),
/// stored by pair like the Gauss-Newton assembly, with their scratch.
#[derive(Debug, Clone, Default)]
pub(crate) struct Secant {
    b: Vec<f64>,
    /// Per row: whether its `B_k` has been updated (is not still exactly 0).
    updated: Vec<bool>,
    r: Vec<f64>,
    s: Vec<f64>,
}

impl Secant {
    /// All-zero approximations for `structure`, or an empty (off) one.
    pub(crate) fn new(structure: &Structure, on: bool) -> Self {
        if !on {
            return Self::default();
        }
        let m = structure.max_row_len;
        Self {
            b: vec![0.0; structure.pair_slot.len()],
            updated: vec![false; structure.dims.rows()],
            r: vec![0.0; m],
            s: vec![0.0; m],
        }
    }

    /// Whether the approximations are kept.
    pub(crate) fn is_on(&self) -> bool {
        !self.b.is_empty()
    }

    /// Partitioned SR1 update (Griewank–Toint) after the step `s = x⁺ − x`: for every row,
    /// with `y = ∇f_k(x⁺) − ∇f_k(x)` on the row's columns and `r = y − B_k s`,
    /// `B_k ← B_k + r rᵀ / (rᵀ s)`, skipped when `|rᵀ s| ≤ 1e-8 ‖r‖ ‖s‖` (SR1's safeguard)
    /// or `r = 0` (a linear row stays exactly 0, and is passed over as soon as its `y` is 0; a
    /// residual of constant entries is not looked at).
    pub(crate) fn update(&mut self, st: &Structure, x: &[f64], x_new: &[f64], jac: &[f64], jac_new: &[f64]) {
        for k in 0..st.dims.rows() {
            let range = st.row_ptr[k]..st.row_ptr[k + 1];
            let entries = &st.row_entries[range.clone()];
            if st.constant_residual[k] || !self.updated[k] && entries.iter().all(|&e| jac_new[e] == jac[e]) {
                continue;
            }
            let bk = &mut self.b[st.pair_ptr[k]..st.pair_ptr[k + 1]];
            let m = entries.len();
            let (r, s) = (&mut self.r[..m], &mut self.s[..m]);
            for (p, (&e, &col)) in entries.iter().zip(&st.row_cols[range]).enumerate() {
                s[p] = x_new[col] - x[col];
                r[p] = jac_new[e] - jac[e];
            }
            // r = y − B s over the symmetric B stored as its upper triangle, row by row: the
            // diagonal entry, then each (p, q > p) for both r_p and r_q.
            let mut b_rows = &bk[..];
            for p in 0..m {
                let Some((b_row, rest)) = b_rows.split_at_checked(m - p) else { break };
                b_rows = rest;
                let (head, tail) = r.split_at_mut(p + 1);
                let (rp, sp) = (&mut head[p], s[p]);
                *rp -= b_row[0] * sp;
                for ((&b, rq), &sq) in b_row[1..].iter().zip(tail).zip(&s[p + 1..]) {
                    *rp -= b * sq;
                    *rq -= b * sp;
                }
            }
            let rs: f64 = r.iter().zip(s.iter()).map(|(a, b)| a * b).sum();
            let (rn, sn) = (norm(r), norm(s));
            if rn == 0.0 || rs.abs() <= 1e-8 * rn * sn {
                continue;
            }
            self.updated[k] = true;
            let mut b_rows = &mut bk[..];
            for p in 0..m {
                let a = r[p] / rs;
                let Some((b_row, rest)) = std::mem::take(&mut b_rows).split_at_mut_checked(m - p) else { break };
                b_rows = rest;
                for (b, &rq) in b_row.iter_mut().zip(&r[p..]) {
                    *b += a * rq;
                }
            }
        }
    }

    /// `k += Σ_k w_k B_k`: the secant estimate of the second-order term.
    pub(crate) fn add_to(&self, st: &Structure, w: &[f64], k: &mut [f64]) {
        for (row, &wk) in w.iter().enumerate() {
            if wk == 0.0 {
                continue;
            }
            let range = st.pair_ptr[row]..st.pair_ptr[row + 1];
            for (&slot, &v) in st.pair_slot[range.clone()].iter().zip(&self.b[range]) {
                k[slot] += wk * v;
            }
        }
    }
}

/// Calls `f(k, v_k)` for the rows with `v_k ≠ 0`, increasing. The values are tested eight at a
/// time for a nonzero one, by OR-ing their bits without the sign (an integer reduction, which
/// vectorises, instead of a branch per row): most of a problem's rows can be inactive
/// inequalities with zero weight (the short path's speed and acceleration limits, 560 of
/// reach.seq's 700 rows).
fn for_nonzero_rows(v: &[f64], mut f: impl FnMut(usize, f64)) {
    const BLOCK: usize = 8;
    for (b, block) in v.chunks(BLOCK).enumerate() {
        if block.iter().fold(0_u64, |bits, x| bits | (x.to_bits() << 1)) != 0 {
            for (i, &x) in block.iter().enumerate() {
                if x != 0.0 {
                    f(BLOCK * b + i, x);
                }
            }
        }
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn slot_of(pattern: &UpperPattern, i: usize, j: usize) -> Result<usize, NlpError> {
    // Every pair was inserted into the pattern above, so this cannot fail; it is checked
    // rather than unwrapped to keep the build path panic-free.
    pattern.slot(i, j).ok_or(NlpError::Internal("pattern is missing an assembled entry"))
}

#[cfg(test)]
mod tests {
    use super::{Structure, for_nonzero_rows};
    use crate::nlp::{Dims, EvalError, Problem};

    /// A structure only: 3 residual rows, 1 equality, 3 inequalities over 4 variables, entries
    /// given in no particular order.
    struct Pattern;

    const ENTRIES: [(usize, usize); 13] =
        [(2, 3), (0, 0), (0, 2), (1, 1), (2, 0), (1, 3), (3, 0), (3, 3), (4, 1), (5, 2), (5, 0), (6, 3), (2, 1)];

    impl Problem for Pattern {
        fn dims(&self) -> Dims {
            Dims { vars: 4, residuals: 3, equalities: 1, inequalities: 3 }
        }

        fn jacobian_structure(&self) -> Vec<(usize, usize)> {
            ENTRIES.to_vec()
        }

        fn eval(&mut self, _: &[f64], _: &mut [f64], _: &mut [f64]) -> Result<(), EvalError> {
            Ok(())
        }
    }

    #[test]
    fn the_gradient_is_c_plus_the_jacobian_transposed_times_the_weights() {
        let structure = Structure::new(&Pattern).expect("structure");
        let jac: Vec<f64> = (0..ENTRIES.len()).map(|e| 0.3 * e as f64 - 1.7).collect();
        let c = [0.5, -0.25, 0.0, 2.0];
        // A zero residual weight and an inactive inequality among the rows.
        let w = [1.5, 0.0, -0.75, 2.0, 0.0, 0.5, -3.0];
        let mut grad = [f64::NAN; 4];
        structure.gradient(&c, &w, &jac, &mut grad);
        let mut expected = c;
        for (e, &(row, col)) in ENTRIES.iter().enumerate() {
            expected[col] += w[row] * jac[e];
        }
        for (g, x) in grad.iter().zip(expected) {
            assert!((g - x).abs() < 1e-12, "{grad:?} vs {expected:?}");
        }
    }

    #[test]
    fn for_nonzero_rows_visits_exactly_the_nonzero_rows_in_order() {
        for len in [0, 1, 7, 8, 9, 17, 30] {
            // Nonzero rows at every third index, a negative zero and NaN among them.
            let v: Vec<f64> = (0..len)
                .map(|i| match i % 3 {
                    0 => 0.0,
                    1 if i == 4 => f64::NAN,
                    1 => -(i as f64),
                    _ => -0.0,
                })
                .collect();
            let mut seen = Vec::new();
            for_nonzero_rows(&v, |k, x| seen.push((k, x.to_bits())));
            let expected: Vec<(usize, u64)> =
                v.iter().enumerate().filter(|&(_, &x)| x != 0.0).map(|(k, x)| (k, x.to_bits())).collect();
            assert_eq!(seen, expected, "length {len}");
        }
        let mut one = None;
        let mut v = vec![0.0; 20];
        v[19] = 1e-300;
        for_nonzero_rows(&v, |k, _| one = Some(k));
        assert_eq!(one, Some(19), "a tiny value in the last, partial block");
    }
}
