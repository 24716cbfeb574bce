//! Symmetric positive-definite solves `K Δ = b` for the Newton system, in a fixed pattern.
//!
//! `K` is stored by its upper triangle (`i ≤ j`) in compressed sparse columns whose pattern is
//! fixed when the solver is built; assembly writes values through precomputed slot indices.
//! Two factorisations share that storage:
//! - **dense**: the values are scattered into the lower triangle of an `n×n` column-major
//!   array and factorised in place as `K = LLᵀ` in the natural order, visiting only the
//!   entries the elimination tree says can be nonzero, then `Ly = b`, `LᵀΔ = y`;
//! - **sparse**: faer's `P K Pᵀ = L Lᵀ` with an AMD permutation `P`; the symbolic analysis
//!   (ordering, elimination tree, pattern of `L`) is done once in [`Cholesky::new`], every
//!   numeric factorisation reuses it with `Par::Seq` and a preallocated workspace.
//!
//! Either reports a non-positive (or non-finite) pivot as [`NotPositiveDefinite`]; the caller
//! raises the damping and retries.
//!
//! # Memory
//! All storage is allocated in [`UpperPattern::new`] and [`Cholesky::new`]; factorising and
//! solving allocate nothing.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use super::NlpError;

/// The fixed upper-triangular CSC pattern of a symmetric `n×n` matrix; always holds the whole
/// diagonal. Rows are sorted within each column.
#[derive(Debug, Clone)]
pub(crate) struct UpperPattern {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    diag: Vec<usize>,
}

impl UpperPattern {
    /// The pattern holding `entries` (each `(i, j)` is stored as `(min, max)`) and the
    /// diagonal. `entries` is sorted and deduplicated in place. Every index must be `< n`.
    pub(crate) fn new(n: usize, entries: &mut Vec<(usize, usize)>) -> Self {
        for e in entries.iter_mut() {
            if e.0 > e.1 {
                *e = (e.1, e.0);
            }
        }
        entries.extend((0..n).map(|i| (i, i)));
        // Column-major order: by column, then row.
        entries.sort_unstable_by_key(|&(i, j)| (j, i));
        entries.dedup();
        let mut col_ptr = vec![0; n + 1];
        let mut row_idx = Vec::with_capacity(entries.len());
        let mut diag = vec![0; n];
        for (slot, &(i, j)) in entries.iter().enumerate() {
            col_ptr[j + 1] += 1;
            row_idx.push(i);
            if i == j {
                diag[i] = slot;
            }
        }
        for j in 0..n {
            col_ptr[j + 1] += col_ptr[j];
        }
        Self { n, col_ptr, row_idx, diag }
    }

    /// Matrix dimension `n`.
    pub(crate) fn dim(&self) -> usize {
        self.n
    }

    /// Number of stored entries (upper triangle with diagonal).
    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// The value slot of entry `(i, j)` (either order), if it is in the pattern.
    pub(crate) fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        let start = *self.col_ptr.get(j)?;
        let end = *self.col_ptr.get(j + 1)?;
        let rows = self.row_idx.get(start..end)?;
        rows.binary_search(&i).ok().map(|k| start + k)
    }

    /// The value slot of each diagonal entry.
    pub(crate) fn diag(&self) -> &[usize] {
        &self.diag
    }

    /// Column pointers (length `n + 1`).
    pub(crate) fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// Row index of every slot.
    pub(crate) fn row_idx(&self) -> &[usize] {
        &self.row_idx
    }
}

/// A factorisation met a non-positive or non-finite pivot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotPositiveDefinite;

/// Cholesky `K = LLᵀ` in a dense column-major `n×n` array (`L` in the lower triangle), that
/// visits only the entries of `L` that can be nonzero in the natural order: column `j` of
/// `L` has the rows of `K[j+1.., j]` and those of its children in the elimination tree
/// (`struct(L_j) = struct(K_{>j, j}) ∪ ⋃_{parent(c) = j} struct(L_c) \ {j}`), found once
/// in [`DenseCholesky::new`]. A band of width `b` costs `n·b²/2` instead of `n³/6`, and a
/// band with a few dense trailing columns (DOFs coupled to every waypoint) stays cheap.
#[derive(Debug, Clone)]
pub(crate) struct DenseCholesky {
    n: usize,
    a: Vec<f64>,
    /// `l_rows[l_ptr[j]..l_ptr[j+1]]`: the rows `i > j` where `L[i][j]` may be nonzero, sorted.
    l_ptr: Vec<usize>,
    l_rows: Vec<usize>,
    /// How many of column `j`'s structural rows the last factorisation left up to its last
    /// nonzero: the rest of the column is exactly zero, and updates and solves skip it.
    l_used: Vec<usize>,
}

impl DenseCholesky {
    fn new(pattern: &UpperPattern) -> Self {
        let n = pattern.dim();
        // nz[i + j·n]: L[i][j] (i > j) may be nonzero. Upper (i, j), i < j, is lower (j, i).
        let mut nz = vec![false; n * n];
        for j in 0..n {
            for slot in pattern.col_ptr[j]..pattern.col_ptr[j + 1] {
                let i = pattern.row_idx[slot];
                if i < j {
                    nz[j + i * n] = true;
                }
            }
        }
        let mut l_ptr = Vec::with_capacity(n + 1);
        let mut l_rows = Vec::new();
        l_ptr.push(0);
        for j in 0..n {
            let first = l_rows.len();
            l_rows.extend((j + 1..n).filter(|&i| nz[i + j * n]));
            // The parent (the first row) inherits the rest of the column's structure.
            if let Some((&parent, rest)) = l_rows[first..].split_first() {
                for &i in rest {
                    nz[i + parent * n] = true;
                }
            }
            l_ptr.push(l_rows.len());
        }
        Self { n, a: vec![0.0; n * n], l_ptr, l_rows, l_used: vec![0; n] }
    }

    /// Scatters the upper-triangle `values` of `pattern` into the lower triangle and
    /// factorises them in place (right-looking: after column `j` is scaled, every later
    /// column `k` in its structure gets `L[i][k] −= L[k][j] · L[i][j]` for its rows `i ≥ k`).
    ///
    /// A column's structure ends where its last nonzero does: entries the pattern allows but
    /// the values leave zero — the rows of inactive inequalities, which have `κ = 0` (the
    /// short path's speed and acceleration limits widen its band from 2 to 3 steps) — cost
    /// nothing when they trail a column, in the factorisation and in the solves.
    fn factorize(&mut self, pattern: &UpperPattern, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        for j in 0..n {
            self.a[j + j * n] = 0.0;
            for &i in &self.l_rows[self.l_ptr[j]..self.l_ptr[j + 1]] {
                self.a[i + j * n] = 0.0;
            }
        }
        for j in 0..n {
            for slot in pattern.col_ptr[j]..pattern.col_ptr[j + 1] {
                // Upper (i, j) is lower (j, i), stored at j + i·n.
                self.a[j + pattern.row_idx[slot] * n] = values[slot];
            }
        }
        for j in 0..n {
            let rows = &self.l_rows[self.l_ptr[j]..self.l_ptr[j + 1]];
            let d = self.a[j + j * n];
            if !(d > 0.0 && d.is_finite()) {
                return Err(NotPositiveDefinite);
            }
            let l = d.sqrt();
            self.a[j + j * n] = l;
            let inv = 1.0 / l;
            for &i in rows {
                self.a[i + j * n] *= inv;
            }
            let used = rows.iter().rposition(|&i| self.a[i + j * n] != 0.0).map_or(0, |p| p + 1);
            self.l_used[j] = used;
            let rows = &rows[..used];
            let (left, right) = self.a.split_at_mut((j + 1) * n);
            let col_j = &left[j * n..];
            // A column whose rows are one range `k..end` (every column of a band) updates
            // contiguous slices, which the compiler vectorises; others go row by row.
            let end = rows.last().map_or(0, |&last| last + 1);
            let contiguous = rows.first().is_some_and(|&first| end - first == rows.len());
            for (p, &k) in rows.iter().enumerate() {
                let f = col_j[k];
                if f == 0.0 {
                    continue;
                }
                let col_k = &mut right[(k - j - 1) * n..(k - j) * n];
                if contiguous {
                    for (target, &l) in col_k[k..end].iter_mut().zip(&col_j[k..end]) {
                        *target -= f * l;
                    }
                } else {
                    for &i in &rows[p..] {
                        col_k[i] -= f * col_j[i];
                    }
                }
            }
        }
        Ok(())
    }

    /// Solves `LLᵀ x = rhs` in place.
    fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = self.n;
        // L y = b by columns: y_j = b_j / L[j][j], then b_i −= L[i][j] y_j.
        for j in 0..n {
            let col = &self.a[j * n..(j + 1) * n];
            let yj = rhs[j] / col[j];
            rhs[j] = yj;
            for &i in &self.l_rows[self.l_ptr[j]..self.l_ptr[j] + self.l_used[j]] {
                rhs[i] -= col[i] * yj;
            }
        }
        // Lᵀ x = y: x_j = (y_j − Σ_i L[i][j] x_i) / L[j][j].
        for j in (0..n).rev() {
            let col = &self.a[j * n..(j + 1) * n];
            let dot: f64 =
                self.l_rows[self.l_ptr[j]..self.l_ptr[j] + self.l_used[j]].iter().map(|&i| col[i] * rhs[i]).sum();
            rhs[j] = (rhs[j] - dot) / col[j];
        }
    }
}

/// faer's sparse `LLᵀ` with the symbolic analysis done once.
pub(crate) struct SparseCholesky {
    matrix: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("n", &self.symbolic.nrows())
            .field("nnz_l", &self.l_values.len())
            .finish_non_exhaustive()
    }
}

impl SparseCholesky {
    fn new(pattern: &UpperPattern) -> Result<Self, NlpError> {
        let n = pattern.dim();
        let matrix = SymbolicSparseColMat::new_checked(n, n, pattern.col_ptr.clone(), None, pattern.row_idx.clone());
        let symbolic = factorize_symbolic_cholesky(
            matrix.as_ref(),
            Side::Upper,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| NlpError::Symbolic(format!("{e:?}")))?;
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|_| NlpError::OutOfMemory)?;
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self { matrix, symbolic, l_values, mem })
    }

    fn factorize(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        let a = SparseColMatRef::new(self.matrix.as_ref(), values);
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.l_values,
                a,
                Side::Upper,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|_| NotPositiveDefinite)?;
        // faer tests only the sign of each pivot: a NaN in K would pass unnoticed.
        if self.l_values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(NotPositiveDefinite) }
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
    }
}

/// The factorisation of the Newton matrix: dense or sparse, chosen when the solver is built.
#[derive(Debug)]
pub(crate) enum Cholesky {
    /// Dense in-place `LLᵀ`.
    Dense(DenseCholesky),
    /// Sparse `LLᵀ` with a reused symbolic analysis (boxed: it is much larger).
    Sparse(Box<SparseCholesky>),
}

impl Cholesky {
    /// Allocates the factorisation for `pattern`; the sparse one runs its symbolic analysis.
    ///
    /// # Errors
    /// [`NlpError::Symbolic`] or [`NlpError::OutOfMemory`] from the sparse analysis.
    pub(crate) fn new(pattern: &UpperPattern, dense: bool) -> Result<Self, NlpError> {
        Ok(if dense {
            Self::Dense(DenseCholesky::new(pattern))
        } else {
            Self::Sparse(Box::new(SparseCholesky::new(pattern)?))
        })
    }

    /// Whether this is the dense path.
    pub(crate) fn is_dense(&self) -> bool {
        matches!(self, Self::Dense(_))
    }

    /// Factorises the matrix whose upper-triangle values (in `pattern` order) are `values`.
    pub(crate) fn factorize(&mut self, pattern: &UpperPattern, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        match self {
            Self::Dense(d) => d.factorize(pattern, values),
            Self::Sparse(s) => s.factorize(values),
        }
    }

    /// Solves `K x = rhs` in place with the last successful factorisation.
    pub(crate) fn solve_in_place(&mut self, rhs: &mut [f64]) {
        match self {
            Self::Dense(d) => d.solve_in_place(rhs),
            Self::Sparse(s) => s.solve_in_place(rhs),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random SPD matrix `AᵀA + I` with a sparse `A`, as triplets of its upper triangle.
    fn spd(n: usize, seed: u64) -> Vec<((usize, usize), f64)> {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut full = vec![0.0; n * n];
        for _ in 0..2 * n {
            let cols: Vec<usize> = (0..3).map(|_| (next() * n as f64) as usize % n).collect();
            let vals: Vec<f64> = (0..3).map(|_| next() - 0.5).collect();
            for (a, &ca) in cols.iter().enumerate() {
                for (b, &cb) in cols.iter().enumerate() {
                    full[ca * n + cb] += vals[a] * vals[b];
                }
            }
        }
        let mut out = Vec::new();
        for j in 0..n {
            for i in 0..=j {
                let v = full[i * n + j] + if i == j { 1.0 } else { 0.0 };
                if v != 0.0 {
                    out.push(((i, j), v));
                }
            }
        }
        out
    }

    /// A diagonally dominant matrix with bandwidth `b` whose last `arrow` columns are dense
    /// (the waypoint problem's shape: a band of waypoints, DOFs coupled to all of them).
    fn band_arrow(n: usize, b: usize, arrow: usize) -> Vec<((usize, usize), f64)> {
        let mut out = Vec::new();
        for j in 0..n {
            for i in 0..=j {
                if j - i <= b || j >= n - arrow {
                    let v = if i == j { 4.0 + n as f64 } else { ((i * 7 + j * 3) % 5) as f64 * 0.1 - 0.2 };
                    out.push(((i, j), v));
                }
            }
        }
        out
    }

    fn check(n: usize, dense: bool) {
        check_triplets(n, &spd(n, 7 + n as u64), dense);
    }

    fn check_triplets(n: usize, triplets: &[((usize, usize), f64)], dense: bool) {
        let mut entries: Vec<(usize, usize)> = triplets.iter().map(|t| t.0).collect();
        let pattern = UpperPattern::new(n, &mut entries);
        let mut values = vec![0.0; pattern.nnz()];
        for &((i, j), v) in triplets {
            let slot = pattern.slot(j, i).expect("entry in pattern");
            values[slot] = v;
        }
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        // b = K x_true from the triplets (symmetric).
        let mut b = vec![0.0; n];
        for &((i, j), v) in triplets {
            b[i] += v * x_true[j];
            if i != j {
                b[j] += v * x_true[i];
            }
        }
        let mut chol = Cholesky::new(&pattern, dense).expect("analysis");
        assert_eq!(chol.is_dense(), dense);
        chol.factorize(&pattern, &values).expect("SPD");
        chol.solve_in_place(&mut b);
        for (x, t) in b.iter().zip(&x_true) {
            assert!((x - t).abs() < 1e-10, "{x} vs {t}");
        }
    }

    #[test]
    fn dense_and_sparse_solve_spd_systems() {
        for n in [1, 2, 5, 17, 40] {
            check(n, true);
            check(n, false);
        }
    }

    #[test]
    fn the_dense_path_visits_only_the_structure_of_l() {
        let (n, b, arrow) = (60, 6, 2);
        let triplets = band_arrow(n, b, arrow);
        check_triplets(n, &triplets, true);
        check_triplets(n, &triplets, false);
        let mut entries: Vec<(usize, usize)> = triplets.iter().map(|t| t.0).collect();
        let dense = DenseCholesky::new(&UpperPattern::new(n, &mut entries));
        // A band does not fill, and the trailing dense columns add at most `arrow` rows to
        // each column: the structure is that of K's lower triangle.
        assert_eq!(dense.l_rows.len(), triplets.len() - n);
    }

    /// Entries of the pattern that are zero in the values (the rows of inactive inequalities)
    /// shorten the columns when they trail them, and a later factorisation with them nonzero
    /// uses the whole structure again.
    #[test]
    fn structural_zeros_trailing_a_column_are_skipped_and_refactorised() {
        let (n, b) = (40, 6);
        let band = band_arrow(n, b, 0);
        let outer_zero: Vec<((usize, usize), f64)> =
            band.iter().map(|&((i, j), v)| ((i, j), if j - i > 3 { 0.0 } else { v })).collect();
        let mut entries: Vec<(usize, usize)> = band.iter().map(|t| t.0).collect();
        let pattern = UpperPattern::new(n, &mut entries);
        let mut chol = DenseCholesky::new(&pattern);
        for (triplets, trimmed) in [(&outer_zero, true), (&band, false), (&outer_zero, true)] {
            check_triplets(n, triplets, true);
            let mut values = vec![0.0; pattern.nnz()];
            for &((i, j), v) in triplets {
                values[pattern.slot(i, j).expect("in pattern")] = v;
            }
            chol.factorize(&pattern, &values).expect("SPD");
            let used: usize = chol.l_used.iter().sum();
            assert_eq!(used < chol.l_rows.len(), trimmed, "{used} of {} rows used", chol.l_rows.len());
        }
    }

    #[test]
    fn indefinite_matrix_is_reported_by_both_paths() {
        // [[1, 2], [2, 1]] has eigenvalues 3 and −1.
        let mut entries = vec![(0, 1)];
        let pattern = UpperPattern::new(2, &mut entries);
        let mut values = vec![0.0; pattern.nnz()];
        values[pattern.slot(0, 0).expect("diag")] = 1.0;
        values[pattern.slot(1, 1).expect("diag")] = 1.0;
        values[pattern.slot(0, 1).expect("off-diagonal")] = 2.0;
        for dense in [true, false] {
            let mut chol = Cholesky::new(&pattern, dense).expect("analysis");
            assert_eq!(chol.factorize(&pattern, &values), Err(NotPositiveDefinite));
        }
        values[pattern.slot(0, 0).expect("diag")] = f64::NAN;
        for dense in [true, false] {
            let mut chol = Cholesky::new(&pattern, dense).expect("analysis");
            assert_eq!(chol.factorize(&pattern, &values), Err(NotPositiveDefinite));
        }
    }

    #[test]
    fn pattern_holds_diagonal_and_normalises_order() {
        let mut entries = vec![(2, 0), (0, 2), (1, 2)];
        let p = UpperPattern::new(3, &mut entries);
        assert_eq!(p.nnz(), 5); // 3 diagonal + (0,2) + (1,2)
        assert_eq!(p.slot(2, 0), p.slot(0, 2));
        assert!(p.slot(0, 1).is_none());
        assert_eq!(p.diag().len(), 3);
        assert_eq!(p.col_ptr(), &[0, 1, 2, 5]);
        assert_eq!(p.row_idx(), &[0, 1, 0, 1, 2]);
    }
}
