//! A trial's stage-specific numbers: each stage reports them as its own typed struct
//! ([`TrialMetrics`]); they travel and are stored as [`Details`], named entries in the
//! order the stage wrote them (the `details` of `metrics.json` and `summary.json`), and
//! readers get the typed struct back with [`Details::read`].

use serde::{Deserialize, Serialize};

/// Named numbers of one trial, in the order they were written: serialised as a list of
/// `[name, value]` pairs. A trial's details can come from more than one stage (a
/// pretraining stage's numbers are booked on the next trial).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Details(Vec<(String, f64)>);

impl Details {
    /// No entries.
    pub fn new() -> Details {
        Details::default()
    }

    /// The entries of typed metrics.
    pub fn of(metrics: &impl TrialMetrics) -> Details {
        Details(
            metrics
                .entries()
                .into_iter()
                .filter_map(|(name, value)| value.map(|v| (name.to_string(), v)))
                .collect(),
        )
    }

    /// The value named `name`, if written.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(k, _)| k == name).map(|(_, v)| *v)
    }

    /// The values named `a` and `b`, when both were written (an optional pair of
    /// entries, such as a step and its cost).
    pub fn pair(&self, a: &str, b: &str) -> Option<(f64, f64)> {
        Some((self.get(a)?, self.get(b)?))
    }

    /// Appends `other`'s entries after these.
    pub fn extend(&mut self, other: Details) {
        self.0.extend(other.0);
    }

    /// The entries as `(name, value)`.
    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.0.iter().map(|(k, v)| (k.as_str(), *v))
    }

    /// Whether there are no entries.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The typed metrics of one stage, if these details hold them.
    pub fn read<M: TrialMetrics>(&self) -> Option<M> {
        M::from_details(self)
    }
}

impl<'a> FromIterator<(&'a str, f64)> for Details {
    fn from_iter<I: IntoIterator<Item = (&'a str, f64)>>(entries: I) -> Details {
        Details(entries.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
    }
}

/// A stage's per-trial numbers as a typed struct, written as named entries.
///
/// # Example
///
/// ```
/// use ebpilco_api::metrics::{Details, TrialMetrics};
///
/// /// What a hypothetical exploration stage reports.
/// #[derive(Debug, PartialEq)]
/// struct PushMetrics {
///     pushes: usize,
///     /// Only when the stage clipped an input.
///     clipped_at: Option<f64>,
/// }
///
/// impl TrialMetrics for PushMetrics {
///     fn entries(&self) -> Vec<(&'static str, Option<f64>)> {
///         vec![("pushes", Some(self.pushes as f64)), ("clipped_at", self.clipped_at)]
///     }
///     fn from_details(d: &Details) -> Option<Self> {
///         Some(PushMetrics { pushes: d.get("pushes")? as usize, clipped_at: d.get("clipped_at") })
///     }
/// }
///
/// let m = PushMetrics { pushes: 3, clipped_at: None };
/// let details = Details::of(&m);
/// assert_eq!(details.iter().collect::<Vec<_>>(), [("pushes", 3.0)]);
/// assert_eq!(details.read::<PushMetrics>(), Some(m));
/// ```
pub trait TrialMetrics: Sized {
    /// `(name, value)` in the order to store them; `None` values are left out.
    fn entries(&self) -> Vec<(&'static str, Option<f64>)>;

    /// The metrics back from stored details; `None` when an entry that is always
    /// written is missing (the details are another stage's).
    fn from_details(details: &Details) -> Option<Self>;
}
