//! Time parameterisation of a planned path: the times of its samples stretched so that every
//! joint keeps its velocity, acceleration and jerk limits, as they are measured on the samples
//! (second-order differences on uneven spacing, at rest at both ends: what an exported
//! `JointTrajectory` carries, see `ros.rs`), with the path itself unchanged.
//!
//! The planner samples its skills at even times; where a skill phase meets the next one the
//! joints can change direction within a sample, which asks an arm for more acceleration than
//! it has. Each pass finds the samples where a joint's acceleration or jerk is over its
//! limit and slows the intervals around them by the factor that brings it within (an
//! acceleration scales with the inverse square of time, a jerk with the inverse cube); a
//! pass never makes an interval shorter, so the motion only slows where it must. If passes
//! run out, the whole motion is slowed evenly by the factor the worst sample still needs,
//! which keeps every limit by construction.

/// The limits of one joint; `None`: not limited.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    pub velocity: Option<f64>,
    pub acceleration: Option<f64>,
    pub jerk: Option<f64>,
}

/// The share of each limit a plan uses at most, so that a controller's tracking has room.
pub const MARGIN: f64 = 0.9;

/// Local passes before the even slow-down.
const PASSES: usize = 60;

/// Derivatives of `y(t)` at every sample: second-order differences on uneven spacing inside,
/// at rest (0) at both ends.
pub fn derivative(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let mut d = vec![0.0; n];
    for i in 1..n.saturating_sub(1) {
        let (h0, h1) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        if h0 <= 0.0 || h1 <= 0.0 {
            continue;
        }
        d[i] = (h0 * h0 * y[i + 1] - h1 * h1 * y[i - 1] + (h1 * h1 - h0 * h0) * y[i])
            / (h0 * h1 * (h0 + h1));
    }
    d
}

/// How far over its limits the motion is at each sample, as the factor by which time there
/// must stretch (1: within): the worst of the joints' velocity (at the sample and over the
/// interval that ends there), acceleration and jerk, each against [`MARGIN`] of its limit.
fn stretch_needed(t: &[f64], columns: &[Vec<f64>], limits: &[Limits]) -> Vec<f64> {
    let mut need = vec![1.0f64; t.len()];
    for (y, l) in columns.iter().zip(limits) {
        if l.velocity.is_none() && l.acceleration.is_none() && l.jerk.is_none() {
            continue;
        }
        let v = derivative(t, y);
        let a = derivative(t, &v);
        let j = derivative(t, &a);
        for i in 0..t.len() {
            let over = |x: f64, limit: Option<f64>, power: f64| {
                limit.map_or(1.0, |m| (x.abs() / (MARGIN * m)).powf(1.0 / power))
            };
            let n = over(v[i], l.velocity, 1.0)
                .max(over(a[i], l.acceleration, 2.0))
                .max(over(j[i], l.jerk, 3.0));
            need[i] = need[i].max(n);
        }
        // The speed over each interval too (what a controller interpolating between the
        // samples moves at).
        if let Some(m) = l.velocity {
            for i in 1..t.len() {
                let h = t[i] - t[i - 1];
                if h > 0.0 {
                    need[i] = need[i].max((y[i] - y[i - 1]).abs() / h / (MARGIN * m));
                }
            }
        }
    }
    need
}

/// New times for the samples `t` (increasing) of a path whose joint values are `columns`
/// (one vector of values a joint, each as long as `t`), so that every joint keeps its
/// `limits`. No interval becomes shorter than it was.
pub fn parameterise(t: &[f64], columns: &[Vec<f64>], limits: &[Limits]) -> Vec<f64> {
    let n = t.len();
    if n < 2 {
        return t.to_vec();
    }
    let mut dt: Vec<f64> = t.windows(2).map(|w| (w[1] - w[0]).max(0.0)).collect();
    let times = |dt: &[f64]| {
        let mut out = Vec::with_capacity(n);
        let mut at = t[0];
        out.push(at);
        for d in dt {
            at += d;
            out.push(at);
        }
        out
    };
    for _ in 0..PASSES {
        let now = times(&dt);
        let need = stretch_needed(&now, columns, limits);
        let worst = need.iter().copied().fold(1.0, f64::max);
        if worst <= 1.0 + 1e-9 {
            return now;
        }
        // Each interval stretches by what the samples around it need (the differences at a
        // sample reach two intervals to each side), a little more so passes settle.
        let mut factor = vec![1.0f64; dt.len()];
        for (i, &k) in need.iter().enumerate() {
            if k <= 1.0 + 1e-9 {
                continue;
            }
            let k = (k * 1.02).min(4.0);
            for f in &mut factor[i.saturating_sub(2)..(i + 2).min(dt.len())] {
                *f = f.max(k);
            }
        }
        for (d, f) in dt.iter_mut().zip(&factor) {
            *d *= f;
        }
    }
    // What the passes left: slow the whole motion evenly (velocity, acceleration and jerk
    // scale by 1/k, 1/k^2, 1/k^3).
    let now = times(&dt);
    let worst = stretch_needed(&now, columns, limits)
        .into_iter()
        .fold(1.0, f64::max);
    if worst > 1.0 {
        for d in &mut dt {
            *d *= worst * (1.0 + 1e-9);
        }
    }
    times(&dt)
}

/// The largest share of its limit that any joint uses anywhere (velocity, acceleration and
/// jerk alike): at most [`MARGIN`] for a parameterised path.
pub fn worst_share(t: &[f64], columns: &[Vec<f64>], limits: &[Limits]) -> f64 {
    let mut worst = 0.0f64;
    for (y, l) in columns.iter().zip(limits) {
        let v = derivative(t, y);
        let a = derivative(t, &v);
        let j = derivative(t, &a);
        for (values, limit) in [(&v, l.velocity), (&a, l.acceleration), (&j, l.jerk)] {
            if let Some(m) = limit {
                worst = values.iter().fold(worst, |w, x| w.max(x.abs() / m));
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_are_exact_on_a_parabola_with_uneven_steps() {
        let t = [0.0, 0.1, 0.25, 0.3, 0.6];
        let y: Vec<f64> = t.iter().map(|t| 3.0 * t * t - t).collect();
        let d = derivative(&t, &y);
        for i in 1..4 {
            assert!((d[i] - (6.0 * t[i] - 1.0)).abs() < 1e-12, "{i}: {}", d[i]);
        }
        assert_eq!((d[0], d[4]), (0.0, 0.0), "at rest at both ends");
    }

    #[test]
    fn a_sharp_turn_is_slowed_where_it_turns_and_nowhere_else() {
        // A joint that runs at 1 rad/s, turns back within one 20 ms sample, and runs back.
        let t: Vec<f64> = (0..201).map(|i| i as f64 * 0.02).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| if t <= 2.0 { t } else { 4.0 - t })
            .collect();
        let limits = [Limits {
            velocity: Some(2.0),
            acceleration: Some(10.0),
            jerk: Some(5000.0),
        }];
        let columns = [y];
        assert!(
            worst_share(&t, &columns, &limits) > 5.0,
            "100 rad/s^2 at the turn"
        );
        let new = parameterise(&t, &columns, &limits);
        let share = worst_share(&new, &columns, &limits);
        assert!(share <= MARGIN + 1e-9, "{share}");
        // Far from the turn (and the start and end) the samples keep their 20 ms.
        assert!(((new[60] - new[59]) - 0.02).abs() < 1e-12);
        assert!(((new[140] - new[139]) - 0.02).abs() < 1e-12);
        assert!(new.windows(2).all(|w| w[1] > w[0]));
        let longer = new[200] - t[200];
        assert!(longer > 0.0 && longer < 2.0, "{longer} s longer");
    }

    #[test]
    fn without_limits_nothing_moves_and_a_still_path_stays() {
        let t = vec![0.0, 0.5, 1.0];
        let columns = [vec![0.0, 1.0, 0.0]];
        assert_eq!(parameterise(&t, &columns, &[Limits::default()]), t);
        let still = [vec![0.3; 3]];
        let limits = [Limits {
            velocity: Some(1.0),
            acceleration: Some(1.0),
            jerk: Some(1.0),
        }];
        assert_eq!(parameterise(&t, &still, &limits), t);
    }
}
