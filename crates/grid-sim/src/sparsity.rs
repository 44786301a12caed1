//! The sparse Jacobian of the detailed d-q model: its pattern from the model's block
//! structure, compressed by column colouring so that forward-mode AD costs one evaluation
//! per colour (a few dozen), not one per state.
//!
//! ## Pattern
//! A bus voltage follows from KCL (`crate::dynamics`), so it reads the currents of the
//! branches at its bus (coupling inductors, lines, R + L loads) and the bus's
//! constant-power filter state: call that set D(b). Then the rows of an inverter's block
//! read its block and D(its bus); a line's rows its own states, D(from) and D(to); an R + L
//! load's and a constant-power filter's rows their own state and D(bus). This over-covers
//! (an inverter's controller rows do not read the bus voltage), which costs a few zeros.
//!
//! ## Check
//! The structure is declared here, apart from the equations: so that a missing dependency
//! cannot pass unseen, [`jacobian`] compares J·r with the directional derivative of the
//! right-hand side along a fixed pseudo-random r, row by row, and refuses a mismatch.

use crate::dual::Dual;
use crate::model::{System, Topology};
use crate::scenario::Fidelity;
use faer::sparse::{SparseColMat, Triplet};

/// The state indices (of the whole state vector) each row reads.
fn rows_of(sys: &System, topo: &Topology) -> Option<Vec<Vec<usize>>> {
    if sys.fidelity != Fidelity::Detailed {
        return None; // the droop model's network is one dense phasor solve
    }
    let nb = sys.buses.len();
    let mut d: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        if let (true, Some(g)) = (topo.connected[k], sys.ig_index(k)) {
            d[ibr.bus].extend([g, g + 1]);
        }
    }
    for (j, l) in sys.lines.iter().enumerate() {
        if let (true, Some(o)) = (topo.closed[j], sys.line_state(j)) {
            d[l.from].extend([o, o + 1]);
            d[l.to].extend([o, o + 1]);
        }
    }
    for (b, db) in d.iter_mut().enumerate() {
        if let Some(o) = sys.rl_state(b) {
            db.extend([o, o + 1]);
        }
    }
    for (c, &b) in sys.cpl_buses().iter().enumerate() {
        d[b].push(sys.cpl_offset(c));
    }
    let mut r: Vec<Vec<usize>> = vec![Vec::new(); sys.nstates()];
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        let o = sys.ibr_offset(k);
        let block: Vec<usize> = (o..o + sys.ibr_len(k))
            .chain(d[ibr.bus].iter().copied())
            .collect();
        for ri in &mut r[o..o + sys.ibr_len(k)] {
            ri.clone_from(&block);
        }
    }
    for (j, l) in sys.lines.iter().enumerate() {
        if let Some(o) = sys.line_state(j) {
            let deps: Vec<usize> = [o, o + 1]
                .into_iter()
                .chain(d[l.from].iter().copied())
                .chain(d[l.to].iter().copied())
                .collect();
            r[o] = deps.clone();
            r[o + 1] = deps;
        }
    }
    for (b, db) in d.iter().enumerate() {
        if let Some(o) = sys.rl_state(b) {
            let deps: Vec<usize> = [o, o + 1].into_iter().chain(db.iter().copied()).collect();
            r[o] = deps.clone();
            r[o + 1] = deps;
        }
    }
    for (c, &b) in sys.cpl_buses().iter().enumerate() {
        let o = sys.cpl_offset(c);
        r[o] = std::iter::once(o).chain(d[b].iter().copied()).collect();
    }
    for row in &mut r {
        row.sort_unstable();
        row.dedup();
    }
    Some(r)
}

/// Greedy colouring of the columns of a pattern given by rows: two columns that share a
/// row get different colours. Returns each column's colour and the number of colours.
pub fn colour(rows: &[Vec<usize>], ncols: usize) -> (Vec<usize>, usize) {
    let mut by_col: Vec<Vec<usize>> = vec![Vec::new(); ncols];
    for (i, r) in rows.iter().enumerate() {
        for &c in r {
            by_col[c].push(i);
        }
    }
    let mut colour = vec![usize::MAX; ncols];
    let mut used = Vec::new();
    let mut count = 0;
    for c in 0..ncols {
        used.clear();
        for &i in &by_col[c] {
            for &o in &rows[i] {
                if colour[o] != usize::MAX {
                    used.push(colour[o]);
                }
            }
        }
        used.sort_unstable();
        used.dedup();
        let k = (0..).find(|k| used.binary_search(k).is_err()).unwrap_or(0);
        colour[c] = k;
        count = count.max(k + 1);
    }
    (colour, count)
}

/// A sparse Jacobian and how it was made.
pub struct SparseJacobian {
    pub matrix: SparseColMat<usize, f64>,
    /// Right-hand-side evaluations (colours).
    pub colours: usize,
    pub nnz: usize,
}

/// The pattern of the right-hand side's rows `rows` (state indices) against the unknowns:
/// column k < `cols.len()` is state `cols[k]`, and `dense` more columns (the islands'
/// frequencies of the steady-state solve) reach every row. `diagonal`: row k also holds
/// column k (the shifts need it). `None` for the droop-only model.
pub fn pattern(
    sys: &System,
    topo: &Topology,
    rows: &[usize],
    cols: &[usize],
    dense: usize,
    diagonal: bool,
) -> Option<Vec<Vec<usize>>> {
    let full = rows_of(sys, topo)?;
    let mut pos = vec![usize::MAX; sys.nstates()];
    for (k, &i) in cols.iter().enumerate() {
        pos[i] = k;
    }
    let nc = cols.len();
    Some(
        rows.iter()
            .enumerate()
            .map(|(k, &i)| {
                let mut r: Vec<usize> = full[i]
                    .iter()
                    .map(|&c| pos[c])
                    .filter(|&c| c != usize::MAX)
                    .chain(nc..nc + dense)
                    .collect();
                if diagonal {
                    r.push(k);
                }
                r.sort_unstable();
                r.dedup();
                r
            })
            .collect(),
    )
}

/// The Jacobian of `f` at `x` with the given row `pattern`, one evaluation per colour, then
/// checked against the directional derivative along a fixed pseudo-random direction;
/// `row_name` names a row in the error.
pub fn compressed(
    pattern: &[Vec<usize>],
    x: &[f64],
    f: &dyn Fn(&[Dual]) -> Vec<Dual>,
    row_name: &dyn Fn(usize) -> String,
) -> crate::Result<SparseJacobian> {
    let n = x.len();
    let (col_colour, colours) = colour(pattern, n);
    let mut trip = Vec::new();
    let mut xd: Vec<Dual> = x.iter().map(|&v| Dual { v, d: 0.0 }).collect();
    for c in 0..colours {
        for (k, xk) in xd.iter_mut().enumerate() {
            xk.d = if col_colour[k] == c { 1.0 } else { 0.0 };
        }
        let y = f(&xd);
        for (r, cols) in pattern.iter().enumerate() {
            for &k in cols {
                if col_colour[k] == c {
                    trip.push(Triplet::new(r, k, y[r].d));
                }
            }
        }
    }
    let nnz = trip.len();
    let matrix = SparseColMat::try_new_from_triplets(pattern.len(), n, &trip)
        .map_err(|e| crate::Error::Computation(format!("sparse Jacobian: {e:?}")))?;
    // The check: J r against the directional derivative along r.
    let mut s: u64 = 0x2545_F491_4F6C_DD1D;
    let r: Vec<f64> = (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect();
    for (xk, rk) in xd.iter_mut().zip(&r) {
        xk.d = *rk;
    }
    let y = f(&xd);
    let m = pattern.len();
    let mut jr = vec![0.0; m];
    let mut mag = vec![0.0; m];
    for (j, rj) in r.iter().enumerate() {
        for (i, v) in matrix.row_idx_of_col(j).zip(matrix.val_of_col(j)) {
            jr[i] += v * rj;
            mag[i] += (v * rj).abs();
        }
    }
    for i in 0..m {
        if (jr[i] - y[i].d).abs() > 1e-9 * (mag[i] + y[i].d.abs()) + 1e-300 {
            return Err(crate::Error::Computation(format!(
                "sparse Jacobian: row {i} ({}) reads a state its declared pattern lacks (J r = {:e}, directional derivative {:e})",
                row_name(i),
                jr[i],
                y[i].d
            )));
        }
    }
    Ok(SparseJacobian {
        matrix,
        colours,
        nnz,
    })
}

/// The Jacobian of `f` (the right-hand side restricted to the `active` states, as in
/// [`crate::analysis`]) at `x`, sparse, with its diagonal explicit; `None` for the
/// droop-only model.
pub fn jacobian(
    sys: &System,
    topo: &Topology,
    active: &[usize],
    x: &[f64],
    f: &dyn Fn(&[Dual]) -> Vec<Dual>,
) -> crate::Result<Option<SparseJacobian>> {
    let Some(p) = pattern(sys, topo, active, active, 0, true) else {
        return Ok(None);
    };
    let names = sys.state_names();
    compressed(&p, x, f, &|i| names[active[i]].clone()).map(Some)
}

/// The connected components of a square matrix's graph (i ~ j when a_ij or a_ji is
/// stored), each as sorted indices, in order of their smallest index: a permutation that
/// makes the matrix block diagonal, so its eigenvalues are those of the blocks.
pub fn components(a: &SparseColMat<usize, f64>) -> Vec<Vec<usize>> {
    let n = a.ncols();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for j in 0..n {
        for i in a.row_idx_of_col(j) {
            let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
            if ri != rj {
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut index_of_root = vec![usize::MAX; n];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for i in 0..n {
        let r = root(&mut parent, i);
        if index_of_root[r] == usize::MAX {
            index_of_root[r] = out.len();
            out.push(Vec::new());
        }
        out[index_of_root[r]].push(i);
    }
    out
}
