//! Overlapping Allan deviation of one evenly sampled series, accumulated in one pass with
//! bounded memory (a few thousand numbers per octave, whatever the record length).
//!
//! With the running sum X_n = Σ_{i<n} y_i, the overlapping Allan variance at τ = m·τ0 is
//! σ²(τ) = Σ_i (X_{i+2m} − 2X_{i+m} + X_i)² / (2 m² · terms), i = 0..=N−2m (IEEE Std 952,
//! Riley's handbook eq. for "overlapping ADEV"). Up to `full_overlap_lag` the sum takes every
//! i (the textbook estimator, what `allantools.oadev` computes); above it, i runs in steps of
//! m / `full_overlap_lag` (a power of two), so each octave keeps a ring of only
//! 2·`full_overlap_lag` + 1 running sums. With the default 1024 steps per cluster the skipped
//! terms are almost perfectly correlated with their neighbours (they share all but 1/1024 of
//! their samples), so the estimate and its degrees of freedom are the fully overlapping ones
//! to well under a per cent (checked against the full estimator in the tests).

/// Default number of cluster offsets per averaging time kept in full before thinning.
pub(crate) const DEFAULT_FULL_OVERLAP_LAG: u64 = 1024;

/// Octaves accumulated: m = 1, 2, 4, … 2^(LEVELS−1) samples (2^31 samples is 248 days at 100 Hz).
const LEVELS: u32 = 32;

/// One averaging time m (samples): the running sums at multiples of `stride`, the last 2·lag+1
/// of them in a ring, and the sum of the squared second differences so far.
#[derive(Debug, Clone)]
struct Octave {
    m: u64,
    stride: u64,
    lag: usize,
    ring: Vec<f64>,
    newest: usize,
    stored: usize,
    sum_squares: f64,
    terms: u64,
}

impl Octave {
    fn new(m: u64, full_overlap_lag: u64) -> Self {
        let stride = (m / full_overlap_lag).max(1);
        let lag = (m / stride) as usize;
        Self { m, stride, lag, ring: Vec::new(), newest: 0, stored: 0, sum_squares: 0.0, terms: 0 }
    }

    fn push(&mut self, running_sum: f64) {
        let capacity = 2 * self.lag + 1;
        // Grows with the data until full, so octaves longer than the record cost only what
        // the record holds.
        // Wrap-arounds by comparison, not `%`: this runs ~40 times per sample.
        let wrap = |i: usize| if i >= capacity { i - capacity } else { i };
        if self.ring.len() < capacity {
            self.ring.push(running_sum);
            self.newest = self.ring.len() - 1;
        } else {
            self.newest = wrap(self.newest + 1);
            self.ring[self.newest] = running_sum;
        }
        self.stored += 1;
        if self.stored >= capacity {
            let oldest = self.ring[wrap(self.newest + 1)];
            let middle = self.ring[wrap(self.newest + 1 + self.lag)];
            let second_difference = running_sum - 2.0 * middle + oldest;
            self.sum_squares += second_difference * second_difference;
            self.terms += 1;
        }
    }
}

/// The overlapping Allan variance of one series at one averaging time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllanPoint {
    /// Averaging time m, samples.
    pub m: u64,
    /// Averaging time, s.
    pub tau_s: f64,
    /// Overlapping Allan variance, in the series' unit squared.
    pub(crate) avar: f64,
    /// Squared second differences summed (N − 2m + 1 when nothing was thinned).
    pub(crate) terms: u64,
    /// Samples in the series.
    pub samples: u64,
}

impl AllanPoint {
    /// Overlapping Allan deviation, in the series' unit.
    pub(crate) fn adev(&self) -> f64 {
        self.avar.sqrt()
    }
}

/// Streams one series in, one sample at a time; [`Self::points`] gives the Allan variances.
#[derive(Debug, Clone)]
pub(crate) struct AllanAccumulator {
    octaves: Vec<Octave>,
    /// First sample, subtracted from every sample so the running sum stays small (a constant
    /// offset does not change the Allan variance, but a 1 g accelerometer summed over millions
    /// of samples would cost digits).
    offset: Option<f64>,
    running_sum: f64,
    samples: u64,
}

impl Default for AllanAccumulator {
    fn default() -> Self {
        Self::new(DEFAULT_FULL_OVERLAP_LAG)
    }
}

impl AllanAccumulator {
    /// An empty accumulator that keeps every cluster offset up to `full_overlap_lag` samples of
    /// averaging time (rounded up to a power of two) and thins above it (`u64::MAX`: never thin, the textbook estimator, with
    /// memory growing as the longest averaging time).
    pub(crate) fn new(full_overlap_lag: u64) -> Self {
        // A power of two, so every stride is one and divides its m.
        let lag = full_overlap_lag.max(1).checked_next_power_of_two().unwrap_or(1 << 63);
        let octaves = (0..LEVELS).map(|k| Octave::new(1 << k, lag)).collect();
        let mut accumulator = Self { octaves, offset: None, running_sum: 0.0, samples: 0 };
        accumulator.push_running_sum();
        accumulator
    }

    fn push_running_sum(&mut self) {
        let n = self.samples;
        let sum = self.running_sum;
        for octave in &mut self.octaves {
            // Octaves whose two clusters cannot fit yet still collect their ring.
            // Strides are powers of two.
            if n & (octave.stride - 1) == 0 {
                octave.push(sum);
            }
        }
    }

    /// Adds the next sample.
    pub(crate) fn push(&mut self, value: f64) {
        let offset = *self.offset.get_or_insert(value);
        self.running_sum += value - offset;
        self.samples += 1;
        self.push_running_sum();
    }

    /// Samples added so far.
    pub(crate) fn samples(&self) -> u64 {
        self.samples
    }

    /// The overlapping Allan variance at every octave m = 1, 2, 4, … with m ≤ N/4 (at least
    /// two clusters of the longest averaging time fit twice over, so the longest point still
    /// rests on ≥ 2 degrees of freedom), for sample interval `tau0_s`.
    pub(crate) fn points(&self, tau0_s: f64) -> Vec<AllanPoint> {
        self.octaves
            .iter()
            .filter(|o| o.terms > 0 && 4 * o.m <= self.samples)
            .map(|o| AllanPoint {
                m: o.m,
                tau_s: o.m as f64 * tau0_s,
                avar: o.sum_squares / (2.0 * (o.m as f64).powi(2) * o.terms as f64),
                terms: o.terms,
                samples: self.samples,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook estimator written out directly, for comparison.
    fn direct_oavar(y: &[f64], m: usize) -> f64 {
        let mut x = vec![0.0];
        for v in y {
            x.push(x.last().unwrap() + v);
        }
        let n = y.len();
        let terms = n + 1 - 2 * m;
        let sum: f64 = (0..terms).map(|i| (x[i + 2 * m] - 2.0 * x[i + m] + x[i]).powi(2)).sum();
        sum / (2.0 * (m * m) as f64 * terms as f64)
    }

    #[test]
    fn streaming_equals_the_direct_formula_without_thinning() {
        // A deterministic but irregular series (no noise model needed to compare two
        // implementations of the same sum).
        let y: Vec<f64> =
            (0..1000).map(|i| ((i * i) % 17) as f64 + (i as f64 * 0.37).sin()).collect();
        let mut acc = AllanAccumulator::new(u64::MAX);
        y.iter().for_each(|v| acc.push(*v));
        let points = acc.points(0.5);
        assert_eq!(points.iter().map(|p| p.m).collect::<Vec<_>>(), [1, 2, 4, 8, 16, 32, 64, 128]);
        for p in points {
            let direct = direct_oavar(&y, p.m as usize);
            assert!((p.avar / direct - 1.0).abs() < 1e-12, "m {}: {} vs {direct}", p.m, p.avar);
            assert_eq!(p.terms, 1001 - 2 * p.m);
            assert_eq!(p.tau_s, 0.5 * p.m as f64);
        }
    }

    #[test]
    fn a_linear_ramp_has_the_closed_form_allan_deviation() {
        // y_i = a·i: every cluster mean differs from the next by a·m, so σ²(m) = (a·m)²/2
        // exactly (IEEE 952: a rate ramp R gives σ = R·τ/√2). Checked with thinning on, where
        // the thinned terms are identical to the others.
        let a = 0.25;
        let mut acc = AllanAccumulator::new(4);
        (0..4096).for_each(|i| acc.push(a * i as f64 + 7.0));
        for p in acc.points(1.0) {
            let expected = (a * p.m as f64).powi(2) / 2.0;
            assert!((p.avar / expected - 1.0).abs() < 1e-9, "m {}: {}", p.m, p.avar);
        }
    }

    #[test]
    fn thinning_keeps_the_estimate_within_a_fraction_of_its_own_spread() {
        // An LCG white series: thinned (lag 8) and full estimators see the same samples. The
        // thinned sum drops terms that share 7/8 of their samples with kept ones; the two
        // estimates differ by much less than the chi-square spread of either.
        let mut state = 12345u64;
        let y: Vec<f64> = (0..1 << 14)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let mut full = AllanAccumulator::new(u64::MAX);
        let mut thin = AllanAccumulator::new(8);
        for v in &y {
            full.push(*v);
            thin.push(*v);
        }
        for (f, t) in full.points(1.0).iter().zip(thin.points(1.0)) {
            assert_eq!(f.m, t.m);
            let edf = (y.len() as f64 / f.m as f64).max(2.0);
            assert!(
                (t.avar / f.avar - 1.0).abs() < 0.25 * (2.0 / edf).sqrt().max(0.01),
                "m {}",
                f.m
            );
        }
    }
}
