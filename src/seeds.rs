//! Seed lists and shards for `ebpilco repeat`: `--seeds 1..=20`, `1..5`, `1,4,9`
//! (ranges and single seeds can be mixed: `1..=3,7`) and `--shard i/n`.

use anyhow::{Result, bail};

/// The most seeds one list may hold (a list is materialised before any run starts).
pub const MAX_SEEDS: usize = 1_000_000;

/// Parses the `--seeds` list: comma-separated items, each `a..=b` (inclusive),
/// `a..b` (exclusive) or a single seed. Seeds keep their written order; duplicates
/// and empty ranges are errors, since each seed is one run folder.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    parse_seed_list("--seeds", text)
}

/// [`parse_seeds`] for the argument `arg` (named in the errors).
pub fn parse_seed_list(arg: &str, text: &str) -> Result<Vec<u64>> {
    let expected = "expected seeds like `1..=20`, `1..21` or `1,2,5` (non-negative integers)";
    let number = |s: &str| -> Result<u64> {
        s.trim()
            .parse::<u64>()
            .map_err(|_| anyhow::anyhow!("{arg}: {:?} is not a seed; {expected}", s.trim()))
    };
    let mut seeds = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for item in text.split(',') {
        let item = item.trim();
        if item.is_empty() {
            bail!("{arg}: empty item in {text:?}; {expected}");
        }
        let range = if let Some((a, b)) = item.split_once("..=") {
            number(a)?..=number(b)?
        } else if let Some((a, b)) = item.split_once("..") {
            let (a, b) = (number(a)?, number(b)?);
            if b == 0 {
                bail!("{arg}: the range {item:?} is empty; {expected}");
            }
            a..=b - 1
        } else {
            let s = number(item)?;
            s..=s
        };
        if range.is_empty() {
            bail!("{arg}: the range {item:?} is empty; {expected}");
        }
        let count = (range.end() - range.start()).saturating_add(1);
        if count > (MAX_SEEDS - seeds.len()) as u64 {
            bail!("{arg}: {text:?} lists more than {MAX_SEEDS} seeds; split the work into several lists");
        }
        for s in range {
            if !seen.insert(s) {
                bail!("{arg}: seed {s} appears twice in {text:?}");
            }
            seeds.push(s);
        }
    }
    Ok(seeds)
}

/// `--shard i/n`: the `i`-th (1-based) of `n` shards.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based index of this shard.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `i/n` with `1 ≤ i ≤ n`.
    pub fn parse(text: &str) -> Result<Shard> {
        let expected = "expected `i/n` with 1 ≤ i ≤ n, e.g. `--shard 2/4`";
        let Some((i, n)) = text.split_once('/') else {
            bail!("--shard: {text:?} is not of the form i/n; {expected}");
        };
        let (Ok(index), Ok(count)) = (i.trim().parse::<usize>(), n.trim().parse::<usize>()) else {
            bail!("--shard: {text:?} is not of the form i/n; {expected}");
        };
        if count == 0 || index == 0 || index > count {
            bail!("--shard: {text:?} is out of range; {expected}");
        }
        Ok(Shard { index, count })
    }

    /// The seeds at the positions `p` (0-based) of `seeds` with `p % n == i − 1`.
    pub fn select(&self, seeds: &[u64]) -> Vec<u64> {
        seeds
            .iter()
            .enumerate()
            .filter(|(p, _)| p % self.count == self.index - 1)
            .map(|(_, &s)| s)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_lists() {
        assert_eq!(parse_seeds("1..=4").unwrap(), [1, 2, 3, 4]);
        assert_eq!(parse_seeds("1..4").unwrap(), [1, 2, 3]);
        assert_eq!(parse_seeds("5, 2,9").unwrap(), [5, 2, 9]);
        assert_eq!(parse_seeds("1..=2,7").unwrap(), [1, 2, 7]);
        assert_eq!(parse_seeds("1..=1000000").unwrap().len(), MAX_SEEDS);
        let err = parse_seeds("1..=100000000").unwrap_err().to_string();
        assert!(err.contains("more than 1000000 seeds"), "{err}");
        assert!(parse_seeds("0..=18446744073709551615").is_err());
        for bad in ["", "1..", "a..=3", "3..=1", "2..2", "1,,2", "-1", "1,1"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_partition_the_list() {
        let seeds = [10, 11, 12, 13, 14];
        let a = Shard::parse("1/2").unwrap().select(&seeds);
        let b = Shard::parse("2/2").unwrap().select(&seeds);
        assert_eq!((a, b), (vec![10, 12, 14], vec![11, 13]));
        for bad in ["0/2", "3/2", "1/0", "1", "a/b", "1/2/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }
}
