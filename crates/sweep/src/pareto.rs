//! Non-dominated sorting (Deb et al., NSGA-II, IEEE Trans. Evol. Comput. 6(2), 2002).

/// Pareto ranks of `points` (every objective to be maximised; pass −x for a minimised one).
/// Rank 0 is the front: no other point is at least as good in every objective and better in
/// one. Ties: points with equal objective vectors do not dominate each other, so they share a
/// rank. NaN counts as worse than every number (a design whose index is undefined never
/// dominates).
pub fn ranks(points: &[Vec<f64>]) -> Vec<usize> {
    let n = points.len();
    let key = |x: f64| if x.is_nan() { f64::NEG_INFINITY } else { x };
    let dominates = |a: &[f64], b: &[f64]| {
        let mut better = false;
        for (&x, &y) in a.iter().zip(b) {
            let (x, y) = (key(x), key(y));
            if x < y {
                return false;
            }
            better |= x > y;
        }
        better
    };
    // For each point: how many dominate it, and which it dominates.
    let mut dominated_by = vec![0usize; n];
    let mut dominates_list: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        for j in i + 1..n {
            if dominates(&points[i], &points[j]) {
                dominates_list[i].push(j);
                dominated_by[j] += 1;
            } else if dominates(&points[j], &points[i]) {
                dominates_list[j].push(i);
                dominated_by[i] += 1;
            }
        }
    }
    let mut rank = vec![usize::MAX; n];
    let mut front: Vec<usize> = (0..n).filter(|&i| dominated_by[i] == 0).collect();
    let mut r = 0;
    while !front.is_empty() {
        let mut next = Vec::new();
        for &i in &front {
            rank[i] = r;
            for &j in &dominates_list[i] {
                dominated_by[j] -= 1;
                if dominated_by[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        front = next;
        r += 1;
    }
    rank
}

#[cfg(test)]
mod tests {
    use super::*;
    use wsmap_test_support::Rng;

    /// The definition, checked pair by pair: the brute-force rank of a point is 1 + the
    /// largest rank of any point dominating it.
    fn brute(points: &[Vec<f64>]) -> Vec<usize> {
        let dom = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x >= y) && a != b;
        let n = points.len();
        let mut rank = vec![0; n];
        // Longest chain of dominators: iterate to a fixed point.
        loop {
            let mut changed = false;
            for i in 0..n {
                for j in 0..n {
                    if dom(&points[j], &points[i]) && rank[i] < rank[j] + 1 {
                        rank[i] = rank[j] + 1;
                        changed = true;
                    }
                }
            }
            if !changed {
                return rank;
            }
        }
    }

    #[test]
    fn matches_the_definition_on_random_sets_with_ties() {
        let mut rng = Rng::new(5);
        for _ in 0..200 {
            let n = 1 + rng.below(30) as usize;
            let m = 1 + rng.below(3) as usize;
            // Small integer grid: many ties and equal points.
            let pts: Vec<Vec<f64>> = (0..n)
                .map(|_| (0..m).map(|_| rng.below(4) as f64).collect())
                .collect();
            assert_eq!(ranks(&pts), brute(&pts), "{pts:?}");
        }
    }

    #[test]
    fn known_fronts() {
        let pts = vec![
            vec![1.0, 5.0],
            vec![2.0, 4.0],
            vec![2.0, 4.0],
            vec![1.0, 4.0],
            vec![0.0, 0.0],
            vec![f64::NAN, 9.0],
        ];
        assert_eq!(ranks(&pts), vec![0, 0, 0, 1, 2, 0]);
    }
}
