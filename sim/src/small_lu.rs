//! The model's small linear solves (the 6x6 Schur system of the 8-DOF motion, the 3x3 of
//! the point-mass and captive forms): LU with partial pivoting written out for a fixed
//! size, with nalgebra's `LU::new(..).solve(..)` arithmetic operation for operation, so
//! the results are the same bit for bit (test `same_bits_as_nalgebra`), about twice as fast
//! (nalgebra's generic version walks views and strides; this is plain fixed-size loops).
//!
//! The sequence, as nalgebra 0.35 `linalg/lu.rs` and `linalg/solve.rs` do it:
//! per column `i`, the pivot is the first row of largest `|a|` from row `i` down (a NaN is
//! never larger); a zero pivot skips the column; rows `i` and the pivot's are swapped;
//! the multipliers are the column times `1 / pivot` (a product, not a quotient); each
//! entry below and right becomes `-u * l + a`. The solve permutes `b` by the same swaps,
//! forward-substitutes with the unit lower triangle and back-substitutes with the upper
//! one, `x_i = b_i / u_ii`, failing (None) on a zero diagonal.

use nalgebra::{SMatrix, SVector};

/// Solves `a x = b` (None when `a` is singular: a zero pivot), bit for bit as
/// `a.lu().solve(b)` in nalgebra.
pub fn solve<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    let mut m = *a;
    let mut swaps = [(0usize, 0usize); N];
    let mut swap_count = 0;
    for i in 0..N {
        let mut pivot_row = i;
        let mut largest = m[(i, i)].abs();
        for r in i + 1..N {
            let v = m[(r, i)].abs();
            if v > largest {
                largest = v;
                pivot_row = r;
            }
        }
        let pivot = m[(pivot_row, i)];
        if pivot == 0.0 {
            continue;
        }
        if pivot_row != i {
            swaps[swap_count] = (i, pivot_row);
            swap_count += 1;
            m.swap_rows(i, pivot_row);
        }
        let inv_pivot = 1.0 / pivot;
        for r in i + 1..N {
            m[(r, i)] *= inv_pivot;
        }
        for c in i + 1..N {
            let u = m[(i, c)];
            for r in i + 1..N {
                m[(r, c)] = -u * m[(r, i)] + m[(r, c)];
            }
        }
    }
    let mut x = *b;
    for &(i, j) in &swaps[..swap_count] {
        x.swap_rows(i, j);
    }
    for i in 0..N.saturating_sub(1) {
        let coeff = x[i];
        for r in i + 1..N {
            x[r] = -coeff * m[(r, i)] + x[r];
        }
    }
    for i in (0..N).rev() {
        let diag = m[(i, i)];
        if diag == 0.0 {
            return None;
        }
        let coeff = x[i] / diag;
        x[i] = coeff;
        for r in 0..i {
            x[r] = -coeff * m[(r, i)] + x[r];
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits<const N: usize>(v: &Option<SVector<f64, N>>) -> Option<Vec<u64>> {
        v.as_ref().map(|v| v.iter().map(|x| x.to_bits()).collect())
    }

    /// Solves 20 000 random systems (with structure: zeros, singular, scaled, NaN) both
    /// ways; `nalgebra` is nalgebra's LU solve of the same system.
    fn check<const N: usize>(
        next: &mut impl FnMut() -> f64,
        nalgebra: impl Fn(&SMatrix<f64, N, N>, &SVector<f64, N>) -> Option<SVector<f64, N>>,
    ) {
        for case in 0..20_000 {
            let mut a = SMatrix::<f64, N, N>::from_fn(|_, _| next());
            let b = SVector::<f64, N>::from_fn(|_, _| next());
            // Some structure: exact zeros, repeated rows, a zero column, scaled rows,
            // a NaN.
            match case % 10 {
                1 => a[(case % N, (case / 3) % N)] = 0.0,
                2 => {
                    let r = a.row(0).into_owned();
                    a.set_row(N - 1, &r);
                }
                3 => a.set_column(case % N, &SVector::<f64, N>::zeros()),
                4 => a.row_mut(case % N).scale_mut(1e-12),
                5 if case % 100 == 5 => a[(0, 0)] = f64::NAN,
                6 => a.fill_lower_triangle(0.0, 1),
                _ => {}
            }
            let ours = solve(&a, &b);
            let theirs = nalgebra(&a, &b);
            assert_eq!(bits(&ours), bits(&theirs), "case {case}: {a} {b}");
        }
    }

    #[test]
    fn same_bits_as_nalgebra() {
        let mut x: u64 = 0x853c_49e6_748f_ea9b;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2f64.powi((x % 7) as i32 - 3)
        };
        check::<6>(&mut next, |a, b| a.lu().solve(b));
        check::<3>(&mut next, |a, b| a.lu().solve(b));
        check::<1>(&mut next, |a, b| a.lu().solve(b));
    }
}
