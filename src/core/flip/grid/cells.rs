//! Cell and row helpers shared by the grid stages: row-parallel slices,
//! cell kinds at any index (edges included), face cells and the
//! extrapolation layer.

use super::*;

/// Rows `[lo, hi)` of a `width`-wide buffer with their row index.
pub(in crate::core::flip) fn rows_mut<T: Send>(
    buf: &mut [T],
    width: usize,
    (lo, hi): (usize, usize),
) -> impl IndexedParallelIterator<Item = (usize, &mut [T])> {
    buf[lo * width..hi * width]
        .par_chunks_mut(width)
        .with_min_len(par::task_len(hi - lo, ROWS_PER_TASK))
        .enumerate()
        .map(move |(k, row)| (lo + k, row))
}

/// Zeroes the rows of a `width`-wide buffer outside `[lo, hi)`.
pub(in crate::core::flip) fn zero_outside<T: Copy + Default>(
    buf: &mut [T],
    width: usize,
    (lo, hi): (usize, usize),
) {
    buf[..lo * width].fill(T::default());
    buf[hi * width..].fill(T::default());
}

/// The faces of cell `(i, j)` in a grid `nx` cells wide: `u` left and
/// right, `v` below and above.
#[inline(always)]
pub(in crate::core::flip) fn cell_faces(nx: usize, i: usize, j: usize) -> [usize; 4] {
    let u = j * (nx + 1) + i;
    let v = j * nx + i;
    [u, u + 1, v, v + nx]
}

/// Kind of cell `(i, j)`; outside the grid, the edge's kind.
#[inline]
pub(in crate::core::flip) fn kind_at(
    kind: &[u8],
    nx: usize,
    ny: usize,
    outside: [u8; 4],
    i: isize,
    j: isize,
) -> u8 {
    if i < 0 {
        outside[0]
    } else if i >= nx as isize {
        outside[1]
    } else if j < 0 {
        outside[2]
    } else if j >= ny as isize {
        outside[3]
    } else {
        kind[j as usize * nx + i as usize]
    }
}

/// Calls `f(i, near)` along row `j`, `near` telling whether air lies among
/// cell `(i, j)` and its eight neighbours (the fluid's surface band): one
/// column of three kinds per cell, slid along the row.
#[inline]
pub(in crate::core::flip) fn air_near_row(
    kind: &[u8],
    nx: usize,
    ny: usize,
    outside: [u8; 4],
    j: usize,
    mut f: impl FnMut(usize, bool),
) {
    let jj = j as isize;
    let air = |i: isize| (-1..=1).any(|dj| kind_at(kind, nx, ny, outside, i, jj + dj) == AIR);
    let (mut left, mut here) = (air(-1), air(0));
    for i in 0..nx {
        let right = air(i as isize + 1);
        f(i, left || here || right);
        (left, here) = (here, right);
    }
}

/// Kinds of the two cells a face of component `axis` separates (left/right
/// for `u`, below/above for `v`).
#[inline]
pub(in crate::core::flip) fn face_cells(
    kind: &[u8],
    nx: usize,
    ny: usize,
    outside: [u8; 4],
    axis: usize,
    i: isize,
    j: isize,
) -> (u8, u8) {
    let (di, dj) = if axis == 0 { (1, 0) } else { (0, 1) };
    (
        kind_at(kind, nx, ny, outside, i - di, j - dj),
        kind_at(kind, nx, ny, outside, i, j),
    )
}

/// `(Σ field, count)` over the 4-neighbours of face `f = (i, j)` in an
/// `fx × fy` face grid that `take` accepts.
#[inline]
pub(in crate::core::flip) fn masked_neighbours(
    field: &[f64],
    fx: usize,
    fy: usize,
    i: usize,
    j: usize,
    take: impl Fn(usize) -> bool,
) -> (f64, u32) {
    let f = j * fx + i;
    let mut sum = 0.0;
    let mut n = 0;
    let mut add = |g: usize| {
        if take(g) {
            sum += field[g];
            n += 1;
        }
    };
    if i > 0 {
        add(f - 1);
    }
    if i + 1 < fx {
        add(f + 1);
    }
    if j > 0 {
        add(f - fx);
    }
    if j + 1 < fy {
        add(f + fx);
    }
    (sum, n)
}

/// One layer of extrapolation: every invalid face with valid 4-neighbours
/// takes their mean and becomes valid.
pub(in crate::core::flip) fn extrapolate_layer(
    field: &mut Vec<f64>,
    valid: &mut Vec<u8>,
    (fx, fy): (usize, usize),
    (lo, hi): (usize, usize),
    tmp: &mut Vec<f64>,
    tmp_valid: &mut Vec<u8>,
) {
    tmp.resize(field.len(), 0.0);
    tmp_valid.resize(field.len(), 0);
    // Rows outside `[lo, hi)` keep their values (in both buffers).
    tmp[..lo * fx].copy_from_slice(&field[..lo * fx]);
    tmp[hi * fx..].copy_from_slice(&field[hi * fx..]);
    tmp_valid[..lo * fx].copy_from_slice(&valid[..lo * fx]);
    tmp_valid[hi * fx..].copy_from_slice(&valid[hi * fx..]);
    let (src, ok) = (&*field, &*valid);
    tmp[lo * fx..hi * fx]
        .par_chunks_mut(fx)
        .zip(tmp_valid[lo * fx..hi * fx].par_chunks_mut(fx))
        .with_min_len(par::task_len(hi - lo, ROWS_PER_TASK))
        .enumerate()
        .map(|(k, r)| (lo + k, r))
        .for_each(|(j, (row, vrow))| {
            for i in 0..fx {
                let f = j * fx + i;
                if ok[f] != 0 {
                    row[i] = src[f];
                    vrow[i] = 1;
                    continue;
                }
                let (sum, n) = masked_neighbours(src, fx, fy, i, j, |g| ok[g] != 0);
                if n > 0 {
                    row[i] = sum / n as f64;
                    vrow[i] = 1;
                } else {
                    row[i] = src[f];
                    vrow[i] = 0;
                }
            }
        });
    std::mem::swap(field, tmp);
    std::mem::swap(valid, tmp_valid);
}
