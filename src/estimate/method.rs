//! The estimates the tables compare: [`Method`], a closed set, and [`MethodMap`], one
//! value per method.
//!
//! The paper's five estimates (FQE, MB and the combinations AVG, SSW, SSWPR) compete in
//! its best / worst counts; its two skylines (ORACLE per tuple, PICK per pair) need the
//! truth; the two peers beyond the paper (OPERA's global weights, docs/method.md §15, and
//! BVFT's pick, §16) are reported beside them and count in neither; so does PSSW, our
//! variant of SSW beyond the paper (§9.1), which the reproduction reports in its own table
//! ([`Method::PAPER`] are the methods of the paper's tables).
//!
//! ```
//! use ssw::estimate::{Method, MethodMap};
//!
//! assert_eq!("sswpr".parse::<Method>()?, Method::Sswpr);
//! assert_eq!(Method::Sswpr.to_string(), "SSWPR");
//! assert!(Method::Pick.is_skyline() && Method::Bvft.is_peer() && Method::Avg.competes());
//!
//! let mut mae = MethodMap::new();
//! mae.insert(Method::Fqe, 1.5);
//! mae.insert(Method::Mb, 2.0);
//! assert_eq!(mae[Method::Fqe], 1.5);
//! assert_eq!(mae.get(Method::Ssw), None);
//! // Serialized by the methods' keys, in table order.
//! assert_eq!(serde_json::to_string(&mae).unwrap(), r#"{"fqe":1.5,"mb":2.0}"#);
//! # Ok::<(), ssw::Error>(())
//! ```

use std::fmt;
use std::ops::Index;

use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Error;

/// One of the estimates the tables compare (see the [module documentation](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// Fitted Q evaluation: the FQE ensemble's median.
    Fqe,
    /// Model-based evaluation: the model-based ensemble's median.
    Mb,
    /// The mean of the two medians.
    Avg,
    /// Soft stability weighting of the two medians (docs/method.md §9).
    Ssw,
    /// SSW through partial rollouts (docs/method.md §10).
    Sswpr,
    /// Skyline: per tuple, whichever median is nearer the truth.
    Oracle,
    /// Skyline: per pair, whichever median has the lower mean error.
    Pick,
    /// Peer: OPERA's global weights over FQE and MB (docs/method.md §15).
    Opera,
    /// Peer: BVFT's pick among the members and medians (docs/method.md §16).
    Bvft,
    /// Variant beyond the paper: SSW against the methods' pooled reference spreads
    /// (docs/method.md §9.1).
    Pssw,
    /// Trajectory-wise importance sampling (docs/method.md §20).
    Is,
    /// Weighted trajectory-wise importance sampling.
    Wis,
    /// Per-decision importance sampling.
    Pdis,
    /// Weighted per-decision importance sampling.
    Wpdis,
    /// Per-decision doubly robust with FQE's Q.
    Dr,
    /// Weighted doubly robust with FQE's Q.
    Wdr,
    /// The mean of every value estimator's value (FQE, MB and the importance-sampling
    /// family; docs/method.md §20).
    AvgAll,
    /// OPERA's weights over every value estimator (docs/method.md §20).
    OperaAll,
}

/// What part a method plays in the tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodKind {
    /// One estimator's ensemble median (FQE, MB).
    Estimator,
    /// A combination of the two medians (AVG, SSW, SSWPR).
    Combination,
    /// A skyline that needs the truth (ORACLE, PICK).
    Skyline,
    /// A published peer of SSW (OPERA, BVFT).
    Peer,
    /// Our variant of a combination, beyond the paper (PSSW).
    Variant,
    /// An estimator weighing the logged returns by the policies' probability ratios
    /// (IS, WIS, PDIS, WPDIS, DR, WDR): only with the behavior's propensities.
    Importance,
    /// An aggregate over every value estimator, FQE, MB and the importance-sampling
    /// family (AVG-ALL, OPERA-ALL): only beside the family.
    Aggregate,
}

impl Method {
    /// How many methods there are.
    pub const COUNT: usize = 18;

    /// The methods of the reproduction's paper tables, in table order: all but the
    /// variant, which has a table of its own (so the paper's tables read as before).
    pub const PAPER: [Method; 9] = [
        Method::Fqe,
        Method::Mb,
        Method::Avg,
        Method::Ssw,
        Method::Sswpr,
        Method::Oracle,
        Method::Pick,
        Method::Opera,
        Method::Bvft,
    ];

    /// The importance-sampling family, in table order.
    pub const IMPORTANCE: [Method; 6] = [
        Method::Is,
        Method::Wis,
        Method::Pdis,
        Method::Wpdis,
        Method::Dr,
        Method::Wdr,
    ];

    /// The aggregates over every value estimator, in table order.
    pub const AGGREGATES: [Method; 2] = [Method::AvgAll, Method::OperaAll];

    /// Every method, in table order: the paper tables', the variant, the
    /// importance-sampling family, then the aggregates over every value estimator.
    pub const ALL: [Method; Method::COUNT] = {
        let mut all = [Method::Pssw; Method::COUNT];
        let mut i = 0;
        while i < Method::PAPER.len() {
            all[i] = Method::PAPER[i];
            i += 1;
        }
        let mut j = 0;
        while j < Method::IMPORTANCE.len() {
            all[Method::PAPER.len() + 1 + j] = Method::IMPORTANCE[j];
            j += 1;
        }
        let mut k = 0;
        while k < Method::AGGREGATES.len() {
            all[Method::PAPER.len() + 1 + Method::IMPORTANCE.len() + k] = Method::AGGREGATES[k];
            k += 1;
        }
        all
    };

    /// The methods of the paper's best / worst counts (estimators and combinations).
    pub const COMPETING: [Method; 5] = [
        Method::Fqe,
        Method::Mb,
        Method::Avg,
        Method::Ssw,
        Method::Sswpr,
    ];

    /// Its name in tables and output: `FQE`, `SSWPR`, ...
    pub fn name(self) -> &'static str {
        match self {
            Method::Fqe => "FQE",
            Method::Mb => "MB",
            Method::Avg => "AVG",
            Method::Ssw => "SSW",
            Method::Sswpr => "SSWPR",
            Method::Oracle => "ORACLE",
            Method::Pick => "PICK",
            Method::Opera => "OPERA",
            Method::Bvft => "BVFT",
            Method::Pssw => "PSSW",
            Method::Is => "IS",
            Method::Wis => "WIS",
            Method::Pdis => "PDIS",
            Method::Wpdis => "WPDIS",
            Method::Dr => "DR",
            Method::Wdr => "WDR",
            Method::AvgAll => "AVG-ALL",
            Method::OperaAll => "OPERA-ALL",
        }
    }

    /// Its key in serialized documents: `fqe`, `sswpr`, ...
    pub fn key(self) -> &'static str {
        match self {
            Method::Fqe => "fqe",
            Method::Mb => "mb",
            Method::Avg => "avg",
            Method::Ssw => "ssw",
            Method::Sswpr => "sswpr",
            Method::Oracle => "oracle",
            Method::Pick => "pick",
            Method::Opera => "opera",
            Method::Bvft => "bvft",
            Method::Pssw => "pssw",
            Method::Is => "is",
            Method::Wis => "wis",
            Method::Pdis => "pdis",
            Method::Wpdis => "wpdis",
            Method::Dr => "dr",
            Method::Wdr => "wdr",
            Method::AvgAll => "avg_all",
            Method::OperaAll => "opera_all",
        }
    }

    /// What part it plays.
    pub fn kind(self) -> MethodKind {
        match self {
            Method::Fqe | Method::Mb => MethodKind::Estimator,
            Method::Avg | Method::Ssw | Method::Sswpr => MethodKind::Combination,
            Method::Oracle | Method::Pick => MethodKind::Skyline,
            Method::Opera | Method::Bvft => MethodKind::Peer,
            Method::Pssw => MethodKind::Variant,
            Method::Is | Method::Wis | Method::Pdis | Method::Wpdis | Method::Dr | Method::Wdr => {
                MethodKind::Importance
            }
            Method::AvgAll | Method::OperaAll => MethodKind::Aggregate,
        }
    }

    /// Whether it competes in the paper's best / worst counts.
    pub fn competes(self) -> bool {
        matches!(self.kind(), MethodKind::Estimator | MethodKind::Combination)
    }

    /// Whether it is a skyline (needs the truth).
    pub fn is_skyline(self) -> bool {
        self.kind() == MethodKind::Skyline
    }

    /// Whether it is a peer beyond the paper.
    pub fn is_peer(self) -> bool {
        self.kind() == MethodKind::Peer
    }

    /// Whether it combines the two medians (AVG, SSW, SSWPR: the ones that can "beat
    /// both").
    pub fn is_combination(self) -> bool {
        self.kind() == MethodKind::Combination
    }

    /// The importance-sampling estimator this method is, if it is one.
    pub fn importance(self) -> Option<crate::ope::importance::IsEstimator> {
        use crate::ope::importance::IsEstimator;
        match self {
            Method::Is => Some(IsEstimator::Is),
            Method::Wis => Some(IsEstimator::Wis),
            Method::Pdis => Some(IsEstimator::Pdis),
            Method::Wpdis => Some(IsEstimator::Wpdis),
            Method::Dr => Some(IsEstimator::Dr),
            Method::Wdr => Some(IsEstimator::Wdr),
            _ => None,
        }
    }

    /// Its position in [`Method::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The method of a serialized key (`fqe`, ...).
    fn of_key(key: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.key() == key)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = Error;

    /// A method by its name, in any case (`SSW`, `ssw`).
    fn from_str(s: &str) -> Result<Self, Error> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                Error::config(
                    "method",
                    format!("{s:?} is not one of {}", names.join(", ")),
                )
            })
    }
}

impl Serialize for Method {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.key())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let key = String::deserialize(deserializer)?;
        Method::of_key(&key).ok_or_else(|| de::Error::unknown_variant(&key, &KEYS))
    }
}

/// The serialized keys, for error messages.
const KEYS: [&str; Method::COUNT] = [
    "fqe",
    "mb",
    "avg",
    "ssw",
    "sswpr",
    "oracle",
    "pick",
    "opera",
    "bvft",
    "pssw",
    "is",
    "wis",
    "pdis",
    "wpdis",
    "dr",
    "wdr",
    "avg_all",
    "opera_all",
];

/// One value per method, for some of the methods (see the [module
/// documentation](self)). Iterates and serializes in [`Method::ALL`] order, as a map from
/// each method's [key](Method::key) to its value.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodMap<T> {
    slots: [Option<T>; Method::COUNT],
}

impl<T> Default for MethodMap<T> {
    fn default() -> Self {
        MethodMap {
            slots: std::array::from_fn(|_| None),
        }
    }
}

impl<T> MethodMap<T> {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// `f(m)` for each of `methods`.
    pub fn from_fn(methods: &[Method], mut f: impl FnMut(Method) -> T) -> Self {
        methods.iter().map(|&m| (m, f(m))).collect()
    }

    /// Sets `method`'s value, returning the one it replaces.
    pub fn insert(&mut self, method: Method, value: T) -> Option<T> {
        self.slots[method.index()].replace(value)
    }

    /// `method`'s value, if the map has one.
    pub fn get(&self, method: Method) -> Option<&T> {
        self.slots[method.index()].as_ref()
    }

    /// `method`'s value, mutably, if the map has one.
    pub fn get_mut(&mut self, method: Method) -> Option<&mut T> {
        self.slots[method.index()].as_mut()
    }

    /// Whether the map has a value for `method`.
    pub fn contains(&self, method: Method) -> bool {
        self.slots[method.index()].is_some()
    }

    /// The methods with a value and their values, in table order.
    pub fn iter(&self) -> impl Iterator<Item = (Method, &T)> {
        Method::ALL
            .into_iter()
            .zip(&self.slots)
            .filter_map(|(m, v)| v.as_ref().map(|v| (m, v)))
    }

    /// The methods with a value, in table order.
    pub fn methods(&self) -> impl Iterator<Item = Method> + '_ {
        self.iter().map(|(m, _)| m)
    }

    /// How many methods have a value.
    pub fn len(&self) -> usize {
        self.slots.iter().filter(|s| s.is_some()).count()
    }

    /// Whether no method has a value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `f` of every value, keyed as here.
    pub fn map<U>(&self, mut f: impl FnMut(Method, &T) -> U) -> MethodMap<U> {
        self.iter().map(|(m, v)| (m, f(m, v))).collect()
    }
}

impl<T> Extend<(Method, T)> for MethodMap<T> {
    /// Sets each method's value, replacing any it had.
    fn extend<I: IntoIterator<Item = (Method, T)>>(&mut self, iter: I) {
        for (m, v) in iter {
            self.insert(m, v);
        }
    }
}

impl<T> FromIterator<(Method, T)> for MethodMap<T> {
    fn from_iter<I: IntoIterator<Item = (Method, T)>>(iter: I) -> Self {
        let mut map = MethodMap::new();
        for (m, v) in iter {
            map.insert(m, v);
        }
        map
    }
}

impl<T> Index<Method> for MethodMap<T> {
    type Output = T;

    /// # Panics
    /// If the map has no value for `method`: maps are built for a fixed set of methods,
    /// so asking for another is a bug in the caller.
    #[track_caller]
    fn index(&self, method: Method) -> &T {
        match self.get(method) {
            Some(v) => v,
            None => panic!(
                "no {method} in this map of {:?}",
                self.methods().collect::<Vec<_>>()
            ),
        }
    }
}

impl<T: Serialize> Serialize for MethodMap<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.len()))?;
        for (m, v) in self.iter() {
            map.serialize_entry(m.key(), v)?;
        }
        map.end()
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for MethodMap<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct MapVisitor<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for MapVisitor<T> {
            type Value = MethodMap<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a map from method keys (fqe, mb, ...) to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut access: A) -> Result<Self::Value, A::Error> {
                let mut map = MethodMap::new();
                while let Some(key) = access.next_key::<String>()? {
                    let m = Method::of_key(&key)
                        .ok_or_else(|| de::Error::unknown_field(&key, &KEYS))?;
                    if map.insert(m, access.next_value()?).is_some() {
                        return Err(de::Error::custom(format!("method {key:?} given twice")));
                    }
                }
                Ok(map)
            }
        }
        deserializer.deserialize_map(MapVisitor(std::marker::PhantomData))
    }
}
