//! What the HTML report draws and lists of a big hole, so its size is bounded whatever the
//! number of stations: each plot series keeps, per bucket of consecutive points, its first and
//! last point and those holding each plotted quantity's minimum and maximum (the curve's shape
//! and every extreme survive; the global ones too, being some bucket's); the station table
//! lists every station up to [`TABLE_ROWS`], beyond that the flagged ones first and an even
//! sample of the others, with a note saying so. The exports (CSV, LAS, WITSML, JSON) keep
//! every station.

/// Buckets of a plot's whole station range (a plot is 600 pixels wide, about 520 of them
/// inside its axes): a bucket is less than a pixel.
pub(super) const PLOT_BUCKETS: usize = 600;

/// Buckets for the plan view's 2σ ellipses (each about 25 points: fewer drawn).
pub(super) const ELLIPSE_BUCKETS: usize = 60;

/// Most station rows the report's table lists.
pub(crate) const TABLE_ROWS: usize = 5_000;

/// The indices (ascending) of the points of a series of `n` a plot draws, given `buckets`
/// buckets for it and the quantities `keys` of each point it shows (a value, the ends of its
/// error bar, ...): every point when that is no more than a bucketed series would keep; else,
/// for each of `buckets` runs of consecutive points, the first, the last and, for each key,
/// the point of its least and of its greatest finite value. At most `buckets × (2 + 2 ×
/// keys.len())` indices.
pub(super) fn keep(n: usize, buckets: usize, keys: &[&dyn Fn(usize) -> f64]) -> Vec<usize> {
    let per_bucket = 2 + 2 * keys.len();
    let buckets = buckets.max(1);
    if n <= buckets * per_bucket {
        return (0..n).collect();
    }
    let mut kept = Vec::with_capacity(buckets * per_bucket);
    let mut chosen = Vec::with_capacity(per_bucket);
    for b in 0..buckets {
        let (lo, hi) = (b * n / buckets, (b + 1) * n / buckets);
        if lo == hi {
            continue;
        }
        chosen.clear();
        chosen.extend([lo, hi - 1]);
        for key in keys {
            let mut least: Option<(usize, f64)> = None;
            let mut greatest: Option<(usize, f64)> = None;
            for i in lo..hi {
                let v = key(i);
                if !v.is_finite() {
                    continue;
                }
                if least.is_none_or(|(_, l)| v < l) {
                    least = Some((i, v));
                }
                if greatest.is_none_or(|(_, g)| v > g) {
                    greatest = Some((i, v));
                }
            }
            chosen.extend(least.into_iter().chain(greatest).map(|(i, _)| i));
        }
        chosen.sort_unstable();
        chosen.dedup();
        kept.extend_from_slice(&chosen);
    }
    kept
}

/// The items of `items` a plot draws: [`keep`] on them, for a series given `buckets` of a
/// plot's [`PLOT_BUCKETS`] (or [`ELLIPSE_BUCKETS`]) and the quantities `keys` it shows.
pub(super) fn thin<'a, T>(
    items: &'a [T],
    buckets: usize,
    keys: &[&dyn Fn(&T) -> f64],
) -> Vec<&'a T> {
    let by_index: Vec<Box<dyn Fn(usize) -> f64 + '_>> = keys
        .iter()
        .map(|key| Box::new(move |i: usize| key(&items[i])) as Box<dyn Fn(usize) -> f64>)
        .collect();
    let keys: Vec<&dyn Fn(usize) -> f64> = by_index.iter().map(|k| k.as_ref()).collect();
    keep(items.len(), buckets, &keys).into_iter().map(|i| &items[i]).collect()
}

/// The buckets of a run of `len` stations among `total` in a plot of `buckets` buckets: its
/// share, at least one.
pub(super) fn share(buckets: usize, len: usize, total: usize) -> usize {
    (buckets * len).checked_div(total).unwrap_or(1).max(1)
}

/// The station rows the report's table lists, of stations whose QC verdicts are `flagged`
/// (true: warn or fail), in station order: every one when there are at most `limit`; else
/// every flagged one (up to `limit`) and, in the rows left, an even sample of the others.
pub(crate) fn table_rows(flagged: &[bool], limit: usize) -> Vec<usize> {
    let n = flagged.len();
    if n <= limit {
        return (0..n).collect();
    }
    let mut rows: Vec<usize> = (0..n).filter(|&i| flagged[i]).take(limit).collect();
    let others = n - flagged.iter().filter(|&&f| f).count();
    let room = limit - rows.len();
    if room > 0 && others > 0 {
        // Every `others / room`-th unflagged station (at least every one), from the first.
        let unflagged = (0..n).filter(|&i| !flagged[i]);
        let step = others.div_ceil(room);
        rows.extend(unflagged.step_by(step));
        rows.sort_unstable();
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noisy curve with a few spikes: min and max of each key, over the whole series and
    /// over each bucket, are those of the full data.
    fn wiggly(n: usize) -> (Vec<f64>, Vec<f64>) {
        let value: Vec<f64> = (0..n)
            .map(|i| {
                let x = i as f64;
                let spike = match i {
                    _ if i == n / 3 => 50.0,
                    _ if i == 2 * n / 3 => -70.0,
                    _ => 0.0,
                };
                (x / 1e4).sin() * 10.0 + ((i * 7919) % 101) as f64 / 100.0 + spike
            })
            .collect();
        let bar: Vec<f64> = (0..n).map(|i| 0.1 + ((i * 104_729) % 997) as f64 / 997.0).collect();
        (value, bar)
    }

    fn extremes(values: impl Iterator<Item = f64>) -> (f64, f64) {
        values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, g), v| (l.min(v), g.max(v)))
    }

    #[test]
    fn a_decimated_series_keeps_every_extreme_of_the_full_data() {
        let n = 1_000_000;
        let (value, bar) = wiggly(n);
        let low = |i: usize| value[i] - bar[i];
        let high = |i: usize| value[i] + bar[i];
        let at = |i: usize| value[i];
        let keys: [&dyn Fn(usize) -> f64; 3] = [&at, &low, &high];
        let kept = keep(n, PLOT_BUCKETS, &keys);
        assert!(kept.len() <= PLOT_BUCKETS * 8, "{}", kept.len());
        assert!(kept.windows(2).all(|w| w[0] < w[1]), "ascending, no repeats");
        assert_eq!((kept[0], *kept.last().unwrap()), (0, n - 1));
        for key in keys {
            assert_eq!(extremes(kept.iter().map(|&i| key(i))), extremes((0..n).map(key)));
        }
        assert_eq!(extremes(kept.iter().map(|&i| value[i])), extremes(value.iter().copied()));
        assert!(kept.contains(&(n / 3)) && kept.contains(&(2 * n / 3)), "the spikes");
        // Each bucket: its extremes are drawn, so the curve's envelope is the full data's.
        for b in 0..PLOT_BUCKETS {
            let (lo, hi) = (b * n / PLOT_BUCKETS, (b + 1) * n / PLOT_BUCKETS);
            let inside = kept.iter().copied().filter(|i| (lo..hi).contains(i));
            for key in keys {
                assert_eq!(extremes(inside.clone().map(key)), extremes((lo..hi).map(key)), "{b}");
            }
        }
    }

    #[test]
    fn a_short_series_is_drawn_whole_and_non_finite_values_are_passed_over() {
        let at = |i: usize| i as f64;
        assert_eq!(keep(100, PLOT_BUCKETS, &[&at]), (0..100).collect::<Vec<_>>());
        let n = 100_000;
        let gappy = |i: usize| if i % 2 == 0 { f64::NAN } else { -(i as f64) };
        let kept = keep(n, 10, &[&gappy]);
        assert!(kept.contains(&(n - 1)) && kept.contains(&1), "{kept:?}");
        assert!(kept.len() <= 40);
    }

    #[test]
    fn a_run_gets_its_share_of_buckets_and_at_least_one() {
        assert_eq!(share(600, 500, 1000), 300);
        assert_eq!(share(600, 1, 1_000_000), 1);
        assert_eq!(share(600, 0, 0), 1);
    }

    #[test]
    fn a_long_table_lists_every_flagged_station_and_an_even_sample_of_the_rest() {
        let n = 1_000_000;
        let flagged: Vec<bool> = (0..n).map(|i| i % 997 == 5).collect();
        let rows = table_rows(&flagged, TABLE_ROWS);
        assert!(rows.len() <= TABLE_ROWS, "{}", rows.len());
        assert!(rows.windows(2).all(|w| w[0] < w[1]));
        let flagged_rows = rows.iter().filter(|&&i| flagged[i]).count();
        assert_eq!(flagged_rows, flagged.iter().filter(|&&f| f).count());
        // The others evenly: no gap between listed unflagged stations much over n / room.
        let others: Vec<usize> = rows.iter().copied().filter(|&i| !flagged[i]).collect();
        let room = TABLE_ROWS - flagged_rows;
        let widest = others.windows(2).map(|w| w[1] - w[0]).max().unwrap();
        assert!(widest <= 2 * n / room, "{widest}");
        assert!(others[0] == 0 && n - others.last().unwrap() <= 2 * n / room);
        assert_eq!(table_rows(&flagged[..10], TABLE_ROWS), (0..10).collect::<Vec<_>>());
        // More flagged stations than rows: the first `limit` of them.
        let all = vec![true; 20];
        assert_eq!(table_rows(&all, 5), [0, 1, 2, 3, 4]);
    }
}
