//! Symmetric positive-definite solves `K Δ = b` for the Newton system, in a fixed pattern.
//!
//! `K` is stored by its upper triangle (`i ≤ j`) in compressed sparse columns whose pattern is
//! fixed when the solver is built; assembly writes values through precomputed slot indices.
//! Two factorisations share that storage:
//! - **dense**: the values are scattered into the lower triangle of an `n×n` row-major array
//!   (column `i` of the upper pattern is row `i` of `L`) and factorised in place as `K = LLᵀ`
//!   in the natural order, row by row, visiting only the entries the elimination tree says can
//!   be nonzero, then `Ly = b`, `LᵀΔ = y` ([`DenseCholesky`]);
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

/// Cholesky `K = LLᵀ` in a dense row-major `n×n` array (`L` in the lower triangle), in the
/// natural order, by rows: for every row `i` and every column `j < i` of its structure,
/// ```text
/// L[i][j] = (K[i][j] − Σ_{k<j} L[i][k]·L[j][k]) / L[j][j],   L[i][i] = √(K[i][i] − Σ_{k<i} L[i][k]²).
/// ```
/// The columns of row `i` are those the elimination tree allows
/// (`struct(L_j) = struct(K_{>j, j}) ∪ ⋃_{parent(c) = j} struct(L_c) \ {j}`, found once in
/// [`DenseCholesky::new`]) from `f_i` on, the first column of row `i` of the factorised values
/// that is not zero: `L` keeps a row's leading zeros, so a row shortened by exact zeros — the
/// rows of inactive inequalities, which have `κ = 0` (the short path's speed and acceleration
/// limits widen its band from 2 to 3 steps) — costs only its nonzero part, in the factorisation
/// and in the solves. Every entry outside a row's structure stays 0, so the sums run either over
/// the contiguous slice `f_i..j` of both rows (a dot product in four independent partial sums,
/// where the row's structure fills at least a quarter of it: a band) or over the row's structural
/// columns (where it is sparse: the short path without running constraints, whose joints are
/// independent chains seven columns apart). A band of width `b` costs `n·b²/2` instead of
/// `n³/6`, and a band with a few dense trailing rows (DOFs coupled to every waypoint) stays
/// cheap.
#[derive(Debug, Clone)]
pub(crate) struct DenseCholesky {
    n: usize,
    /// Row `i` of `L` at `a[i·n..(i + 1)·n]`.
    a: Vec<f64>,
    /// `l_cols[l_ptr[i]..l_ptr[i+1]]`: the columns `j < i` where `L[i][j]` may be nonzero,
    /// sorted.
    l_ptr: Vec<usize>,
    l_cols: Vec<usize>,
    /// Of the last factorisation, per row: `f_i` (`L[i][j] = 0` for `j < f_i`), where its
    /// columns from `f_i` on start in `l_cols`, and whether they fill at least half of `f_i..i`.
    first: Vec<usize>,
    start: Vec<usize>,
    contiguous: Vec<bool>,
    /// `1 / L[i][i]` of the last factorisation.
    inv_diag: Vec<f64>,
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
        // Column by column, the parent (a column's first row) inherits the rest of its
        // structure; the rows then list their columns in increasing order.
        let mut rows_of_col = Vec::new();
        let mut row_cols: Vec<Vec<usize>> = vec![Vec::new(); n];
        for j in 0..n {
            rows_of_col.clear();
            rows_of_col.extend((j + 1..n).filter(|&i| nz[i + j * n]));
            if let Some((&parent, rest)) = rows_of_col.split_first() {
                for &i in rest {
                    nz[i + parent * n] = true;
                }
            }
            for &i in &rows_of_col {
                row_cols[i].push(j);
            }
        }
        let mut l_ptr = Vec::with_capacity(n + 1);
        l_ptr.push(0);
        let mut l_cols = Vec::with_capacity(row_cols.iter().map(Vec::len).sum());
        for cols in &row_cols {
            l_cols.extend_from_slice(cols);
            l_ptr.push(l_cols.len());
        }
        Self {
            n,
            a: vec![0.0; n * n],
            start: l_ptr[..n].to_vec(),
            l_ptr,
            l_cols,
            first: (0..n).collect(),
            contiguous: vec![true; n],
            inv_diag: vec![0.0; n],
        }
    }

    /// Scatters the upper-triangle `values` of `pattern` into the lower triangle (column `i`
    /// of the upper pattern is row `i` of `L`) and factorises them in place, row by row.
    fn factorize(&mut self, pattern: &UpperPattern, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        for i in 0..n {
            let cols = &self.l_cols[self.l_ptr[i]..self.l_ptr[i + 1]];
            let row = &mut self.a[i * n..(i + 1) * n];
            row[cols.first().map_or(i, |&c| c)..=i].fill(0.0);
            let slots = pattern.col_ptr[i]..pattern.col_ptr[i + 1];
            let (rows_k, values_k) = (&pattern.row_idx[slots.clone()], &values[slots]);
            for (&j, &v) in rows_k.iter().zip(values_k) {
                row[j] = v;
            }
            // The pattern's rows are sorted: the first nonzero value is the row's first.
            let first = rows_k.iter().zip(values_k).find(|&(_, &v)| v != 0.0).map_or(i, |(&j, _)| j.min(i));
            let start = cols.partition_point(|&j| j < first);
            self.first[i] = first;
            self.start[i] = self.l_ptr[i] + start;
            self.contiguous[i] = 4 * (cols.len() - start) >= i - first;
        }
        for i in 0..n {
            let (done, rest) = self.a.split_at_mut(i * n);
            let row = &mut rest[..n];
            let cols = &self.l_cols[self.start[i]..self.l_ptr[i + 1]];
            let fi = self.first[i];
            let d = if self.contiguous[i] {
                for &j in cols {
                    let lo = fi.max(self.first[j]);
                    let sum = dot(&row[lo..j], &done[j * n + lo..j * n + j]);
                    row[j] = (row[j] - sum) * self.inv_diag[j];
                }
                row[i] - dot(&row[fi..i], &row[fi..i])
            } else {
                for (p, &j) in cols.iter().enumerate() {
                    let sum = sparse_dot(&cols[..p], row, &done[j * n..(j + 1) * n]);
                    row[j] = (row[j] - sum) * self.inv_diag[j];
                }
                row[i] - sparse_dot(cols, row, row)
            };
            if !(d > 0.0 && d.is_finite()) {
                return Err(NotPositiveDefinite);
            }
            let l = d.sqrt();
            row[i] = l;
            self.inv_diag[i] = 1.0 / l;
        }
        Ok(())
    }

    /// Solves `LLᵀ x = rhs` in place.
    fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = self.n;
        // L y = b by rows: y_i = (b_i − Σ_j L[i][j] y_j) / L[i][i].
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            let (done, rest) = rhs.split_at_mut(i);
            let sum = if self.contiguous[i] {
                let fi = self.first[i];
                dot(&row[fi..i], &done[fi..])
            } else {
                sparse_dot(&self.l_cols[self.start[i]..self.l_ptr[i + 1]], row, done)
            };
            rest[0] = (rest[0] - sum) * self.inv_diag[i];
        }
        // Lᵀ x = y by rows of L, last first: x_i = y_i / L[i][i], then y_j −= L[i][j] x_i.
        for i in (0..n).rev() {
            let row = &self.a[i * n..(i + 1) * n];
            let (head, rest) = rhs.split_at_mut(i);
            let xi = rest[0] * self.inv_diag[i];
            rest[0] = xi;
            if self.contiguous[i] {
                let fi = self.first[i];
                for (y, &l) in head[fi..].iter_mut().zip(&row[fi..i]) {
                    *y -= l * xi;
                }
            } else {
                for &j in &self.l_cols[self.start[i]..self.l_ptr[i + 1]] {
                    head[j] -= row[j] * xi;
                }
            }
        }
    }
}

/// `Σ_{k ∈ cols} a_k b_k`.
fn sparse_dot(cols: &[usize], a: &[f64], b: &[f64]) -> f64 {
    cols.iter().map(|&k| a[k] * b[k]).sum()
}

/// `Σ a_k b_k` over two slices of one length, in four independent partial sums (which the
/// compiler vectorises; one running sum is a chain of dependent additions).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (a4, a_rest) = a.as_chunks::<4>();
    let (b4, b_rest) = b.as_chunks::<4>();
    let mut acc = [0.0; 4];
    for (x, y) in a4.iter().zip(b4) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut sum = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in a_rest.iter().zip(b_rest) {
        sum += x * y;
    }
    sum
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
        assert_eq!(dense.l_cols.len(), triplets.len() - n);
    }

    /// Entries of the pattern that are zero in the values (the rows of inactive inequalities)
    /// shorten the rows when they lead them, and a later factorisation with them nonzero
    /// uses the whole structure again.
    #[test]
    fn structural_zeros_leading_a_row_are_skipped_and_refactorised() {
        let (n, b) = (40, 6);
        let band = band_arrow(n, b, 0);
        let outer_zero: Vec<((usize, usize), f64)> =
            band.iter().map(|&((i, j), v)| ((i, j), if j - i > 3 { 0.0 } else { v })).collect();
        let mut entries: Vec<(usize, usize)> = band.iter().map(|t| t.0).collect();
        let pattern = UpperPattern::new(n, &mut entries);
        let mut chol = DenseCholesky::new(&pattern);
        for (triplets, width) in [(&outer_zero, 3), (&band, b), (&outer_zero, 3)] {
            check_triplets(n, triplets, true);
            let mut values = vec![0.0; pattern.nnz()];
            for &((i, j), v) in triplets {
                values[pattern.slot(i, j).expect("in pattern")] = v;
            }
            chol.factorize(&pattern, &values).expect("SPD");
            // Row i starts at its first nonzero value, at most `width` before the diagonal.
            for (i, &first) in chol.first.iter().enumerate() {
                let expected = triplets.iter().filter(|&&((_, j), v)| j == i && v != 0.0).map(|t| t.0.0).min();
                assert_eq!(Some(first), expected, "row {i}");
                assert!(first + width >= i, "row {i} starts at {first}");
            }
            assert!(chol.first.iter().enumerate().any(|(i, &first)| first + width == i));
        }
    }

    /// Independent chains interleaved `stride` columns apart (the short path without running
    /// constraints: each joint couples only with itself one and two steps away) leave the
    /// rows sparse within their span, which are then summed over their structure; a band is
    /// summed over contiguous slices. Both solve.
    #[test]
    fn sparse_rows_are_summed_over_their_structure_and_bands_contiguously() {
        let (n, stride) = (70, 7);
        let mut chains = Vec::new();
        for j in 0..n {
            chains.push(((j, j), 6.0));
            for (lag, v) in [(stride, -4.0), (2 * stride, 1.0)] {
                if j >= lag {
                    chains.push(((j - lag, j), v));
                }
            }
        }
        for (triplets, sparse_rows) in [(chains, true), (band_arrow(n, 6, 0), false)] {
            check_triplets(n, &triplets, true);
            let mut entries: Vec<(usize, usize)> = triplets.iter().map(|t| t.0).collect();
            let pattern = UpperPattern::new(n, &mut entries);
            let mut values = vec![0.0; pattern.nnz()];
            for &((i, j), v) in &triplets {
                values[pattern.slot(i, j).expect("in pattern")] = v;
            }
            let mut chol = DenseCholesky::new(&pattern);
            chol.factorize(&pattern, &values).expect("SPD");
            // A chain does not fill: row i ≥ 7 has the columns i − 7 and i − 14 (if ≥ 0), one
            // or two in a span of 7 or 14; the first 7 rows have none.
            let sparse = chol.contiguous.iter().filter(|&&c| !c).count();
            assert_eq!(sparse == n - stride, sparse_rows, "{sparse} sparse rows");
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
