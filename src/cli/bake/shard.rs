//! `--shard I/N | auto | auto/N`: which part of the lights this run bakes, given on the command
//! line or taken from the job scheduler's environment (see `docs/cluster.md`).
//!
//! Shard I of N bakes a contiguous block of the lights, the first `L % N` shards one light more,
//! so that `merge OUT shard0 shard1 ... shardN-1` lays the entries out in the unsharded order and
//! writes the unsharded bake byte for byte.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use shadow_volume::bake::svol::{Provenance, ProvenanceError};

/// The shard count for a Kubernetes Indexed Job, which does not export its completion count.
pub const SHARD_COUNT_VAR: &str = "SHADOW_VOLUME_SHARD_COUNT";
/// Set by Kubernetes in each pod of an Indexed Job: 0 .. completions - 1.
pub const KUBERNETES_INDEX_VAR: &str = "JOB_COMPLETION_INDEX";
const SLURM_ID: &str = "SLURM_ARRAY_TASK_ID";
const SLURM_COUNT: &str = "SLURM_ARRAY_TASK_COUNT";
const SLURM_MIN: &str = "SLURM_ARRAY_TASK_MIN";
const SLURM_MAX: &str = "SLURM_ARRAY_TASK_MAX";
const SLURM_STEP: &str = "SLURM_ARRAY_TASK_STEP";
/// Every variable `--shard auto` reads.
#[cfg(test)]
pub const ALL_VARS: [&str; 7] =
    [SHARD_COUNT_VAR, KUBERNETES_INDEX_VAR, SLURM_ID, SLURM_COUNT, SLURM_MIN, SLURM_MAX, SLURM_STEP];

/// Shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    fn new(index: usize, count: usize) -> Result<Shard, ShardError> {
        if count == 0 {
            return Err(ShardError::ZeroCount);
        }
        if index >= count {
            return Err(ShardError::IndexOutOfRange { index, count });
        }
        Ok(Shard { index, count })
    }

    /// The positions, in the full list of `lights`, that this shard bakes: the split
    /// [`Provenance::shard`] makes, restated in `usize` for the tests to check it against.
    #[cfg(test)]
    pub fn lights(&self, lights: usize) -> std::ops::Range<usize> {
        let start = |i: usize| i * (lights / self.count) + i.min(lights % self.count);
        start(self.index)..start(self.index + 1)
    }

    /// This shard of the bake `whole`: its provenance, holding the lights [`Shard::lights`] names.
    pub fn of(&self, whole: Provenance) -> Result<Provenance, ProvenanceError> {
        let too_large = || ProvenanceError::TooLarge { what: "the shard count" };
        let (index, count) = (u32::try_from(self.index), u32::try_from(self.count));
        whole.shard(index.map_err(|_| too_large())?, count.map_err(|_| too_large())?)
    }

    /// `path` with every `{shard}` replaced by the index.
    pub fn path(&self, path: &Path) -> PathBuf {
        match path.to_str() {
            Some(text) if text.contains(PLACEHOLDER) => {
                PathBuf::from(text.replace(PLACEHOLDER, &self.index.to_string()))
            }
            _ => path.to_path_buf(),
        }
    }
}

/// Stands for the shard index in output paths.
pub const PLACEHOLDER: &str = "{shard}";

/// Whether `path` holds [`PLACEHOLDER`].
pub fn has_placeholder(path: &Path) -> bool {
    path.to_str().is_some_and(|text| text.contains(PLACEHOLDER))
}

/// `--shard` as given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `I/N`.
    Given(Shard),
    /// `auto`, or `auto/N` with the count given.
    Auto { count: Option<usize> },
}

/// Where the shard came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    CommandLine,
    Kubernetes,
    Slurm,
}

impl Source {
    pub fn name(self) -> &'static str {
        match self {
            Source::CommandLine => "command line",
            Source::Kubernetes => "kubernetes",
            Source::Slurm => "slurm",
        }
    }
}

/// Why `--shard auto` found no shard.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    #[error(
        "--shard auto: no job array in the environment: neither {KUBERNETES_INDEX_VAR} (a Kubernetes Indexed Job) nor {SLURM_ID} (a Slurm job array) is set; give --shard I/N outside a scheduler"
    )]
    NoScheduler,
    #[error(
        "--shard auto: both {KUBERNETES_INDEX_VAR} (Kubernetes) and {SLURM_ID} (Slurm) are set, so the shard is ambiguous; unset one, or give --shard I/N"
    )]
    BothSchedulers,
    #[error("--shard auto: {var}={value:?} is not a whole number")]
    NotANumber { var: &'static str, value: String },
    #[error("--shard auto: {var} is not set{hint}")]
    Missing { var: &'static str, hint: &'static str },
    #[error(
        "--shard auto: {KUBERNETES_INDEX_VAR} is set but the shard count is not: give --shard auto/N (N = the Job's completions) or set {SHARD_COUNT_VAR}"
    )]
    KubernetesCount,
    #[error("--shard auto/{given}: but {var}={found}; the counts must agree")]
    CountMismatch { given: usize, var: &'static str, found: usize },
    #[error(
        "--shard auto: the Slurm array {min}..={max} step {step} is not the {count} contiguous tasks {SLURM_COUNT} says; submit it as --array=0-{last}",
        last = count.saturating_sub(1)
    )]
    SlurmNotContiguous { min: usize, max: usize, step: usize, count: usize },
    #[error("--shard auto: {SLURM_ID}={id} is not in the array {min}..={max} step {step}")]
    SlurmIdOutside { id: usize, min: usize, max: usize, step: usize },
    #[error("shard count 0: needs at least one shard")]
    ZeroCount,
    #[error("shard {index} of {count}: needs 0 <= index < count")]
    IndexOutOfRange { index: usize, count: usize },
}

impl FromStr for ShardArg {
    type Err = String;
    fn from_str(text: &str) -> Result<ShardArg, String> {
        let number =
            |s: &str| s.trim().parse::<usize>().map_err(|_| format!("shard {text:?}: {s:?} is not a whole number"));
        if text == "auto" {
            return Ok(ShardArg::Auto { count: None });
        }
        if let Some(n) = text.strip_prefix("auto/") {
            let count = number(n)?;
            if count == 0 {
                return Err(format!("shard {text:?}: needs at least one shard"));
            }
            return Ok(ShardArg::Auto { count: Some(count) });
        }
        let (i, n) =
            text.split_once('/').ok_or_else(|| format!("shard {text:?}: expected I/N (e.g. 0/4), auto or auto/N"))?;
        let (index, count) = (number(i)?, number(n)?);
        Shard::new(index, count).map(ShardArg::Given).map_err(|_| {
            let n = count.max(1);
            format!("shard {text:?}: needs 0 <= I < N, e.g. 0/{n} .. {}/{n}", n - 1)
        })
    }
}

impl ShardArg {
    /// The shard, reading the scheduler's variables through `env` for `auto`.
    pub fn resolve(self, env: impl Fn(&str) -> Option<String>) -> Result<(Shard, Source), ShardError> {
        let given = match self {
            ShardArg::Given(shard) => return Ok((shard, Source::CommandLine)),
            ShardArg::Auto { count } => count,
        };
        let number = |var: &'static str| -> Result<Option<usize>, ShardError> {
            env(var).map(|value| value.trim().parse().map_err(|_| ShardError::NotANumber { var, value })).transpose()
        };
        let required = |var: &'static str, hint: &'static str| number(var)?.ok_or(ShardError::Missing { var, hint });
        let agree = |var: &'static str, found: usize| match given {
            Some(n) if n != found => Err(ShardError::CountMismatch { given: n, var, found }),
            _ => Ok(found),
        };
        match (number(KUBERNETES_INDEX_VAR)?, number(SLURM_ID)?) {
            (None, None) => Err(ShardError::NoScheduler),
            (Some(_), Some(_)) => Err(ShardError::BothSchedulers),
            (Some(index), None) => {
                let count = match (given, number(SHARD_COUNT_VAR)?) {
                    (None, None) => return Err(ShardError::KubernetesCount),
                    (_, Some(found)) => agree(SHARD_COUNT_VAR, found)?,
                    (Some(n), None) => n,
                };
                Ok((Shard::new(index, count)?, Source::Kubernetes))
            }
            (None, Some(id)) => {
                const SET_BY_SLURM: &str = " (Slurm sets it in every task of a job array)";
                let count = agree(SLURM_COUNT, required(SLURM_COUNT, SET_BY_SLURM)?)?;
                // Task ids run from MIN, not necessarily 0 (--array=1-8).
                let min = required(SLURM_MIN, SET_BY_SLURM)?;
                let step = number(SLURM_STEP)?.unwrap_or(1).max(1);
                let max = number(SLURM_MAX)?.unwrap_or(min + step * count.saturating_sub(1));
                if max < min || (max - min) % step != 0 || (max - min) / step + 1 != count {
                    return Err(ShardError::SlurmNotContiguous { min, max, step, count });
                }
                if id < min || id > max || (id - min) % step != 0 {
                    return Err(ShardError::SlurmIdOutside { id, min, max, step });
                }
                Ok((Shard::new((id - min) / step, count)?, Source::Slurm))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn resolve(arg: &str, vars: &[(&str, &str)]) -> Result<(Shard, Source), ShardError> {
        let env: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        arg.parse::<ShardArg>().unwrap().resolve(|name| env.get(name).cloned())
    }

    fn shard(index: usize, count: usize) -> Shard {
        Shard { index, count }
    }

    #[test]
    fn parses_given_and_auto() {
        assert_eq!("2/5".parse(), Ok(ShardArg::Given(shard(2, 5))));
        assert_eq!("auto".parse(), Ok(ShardArg::Auto { count: None }));
        assert_eq!("auto/4".parse(), Ok(ShardArg::Auto { count: Some(4) }));
        for bad in ["3/3", "0/0", "1", "a/2", "auto/0", "auto/x", "automatic"] {
            assert!(bad.parse::<ShardArg>().is_err(), "{bad}");
        }
    }

    #[test]
    fn kubernetes_index_with_the_count_given_or_from_the_environment() {
        let k = Source::Kubernetes;
        assert_eq!(resolve("auto/4", &[(KUBERNETES_INDEX_VAR, "3")]), Ok((shard(3, 4), k)));
        assert_eq!(resolve("auto", &[(KUBERNETES_INDEX_VAR, "0"), (SHARD_COUNT_VAR, "2")]), Ok((shard(0, 2), k)));
        assert_eq!(resolve("auto", &[(KUBERNETES_INDEX_VAR, "1")]), Err(ShardError::KubernetesCount));
        assert_eq!(
            resolve("auto/4", &[(KUBERNETES_INDEX_VAR, "4")]),
            Err(ShardError::IndexOutOfRange { index: 4, count: 4 })
        );
        assert_eq!(
            resolve("auto/4", &[(KUBERNETES_INDEX_VAR, "1"), (SHARD_COUNT_VAR, "3")]),
            Err(ShardError::CountMismatch { given: 4, var: SHARD_COUNT_VAR, found: 3 })
        );
        assert_eq!(
            resolve("auto/4", &[(KUBERNETES_INDEX_VAR, "-1")]),
            Err(ShardError::NotANumber { var: KUBERNETES_INDEX_VAR, value: "-1".into() })
        );
    }

    #[test]
    fn slurm_task_ids_count_from_the_array_minimum() {
        let s = Source::Slurm;
        fn array(id: &str) -> [(&str, &str); 4] {
            [(SLURM_ID, id), (SLURM_COUNT, "3"), (SLURM_MIN, "1"), (SLURM_MAX, "3")]
        }
        assert_eq!(resolve("auto", &array("1")), Ok((shard(0, 3), s)));
        assert_eq!(resolve("auto", &array("3")), Ok((shard(2, 3), s)));
        assert_eq!(resolve("auto/3", &array("2")), Ok((shard(1, 3), s)));
        assert!(matches!(resolve("auto/4", &array("2")), Err(ShardError::CountMismatch { given: 4, .. })));
        assert!(matches!(resolve("auto", &array("4")), Err(ShardError::SlurmIdOutside { id: 4, .. })));
        // --array=10-14:2 is three tasks, 10, 12, 14.
        let stepped =
            |id| [(SLURM_ID, id), (SLURM_COUNT, "3"), (SLURM_MIN, "10"), (SLURM_MAX, "14"), (SLURM_STEP, "2")];
        assert_eq!(resolve("auto", &stepped("12")), Ok((shard(1, 3), s)));
        assert!(matches!(resolve("auto", &stepped("11")), Err(ShardError::SlurmIdOutside { .. })));
        // --array=1,5,9: not a range.
        let list = [(SLURM_ID, "5"), (SLURM_COUNT, "3"), (SLURM_MIN, "1"), (SLURM_MAX, "9")];
        assert!(matches!(resolve("auto", &list), Err(ShardError::SlurmNotContiguous { .. })));
        assert!(matches!(
            resolve("auto", &[(SLURM_ID, "1"), (SLURM_MIN, "0")]),
            Err(ShardError::Missing { var: SLURM_COUNT, .. })
        ));
        assert!(matches!(
            resolve("auto", &[(SLURM_ID, "1"), (SLURM_COUNT, "2")]),
            Err(ShardError::Missing { var: SLURM_MIN, .. })
        ));
    }

    #[test]
    fn no_scheduler_or_two_are_errors() {
        assert_eq!(resolve("auto/2", &[]), Err(ShardError::NoScheduler));
        assert_eq!(resolve("auto", &[(KUBERNETES_INDEX_VAR, "0"), (SLURM_ID, "0")]), Err(ShardError::BothSchedulers));
        // A given shard ignores the environment.
        assert_eq!(resolve("1/2", &[(SLURM_ID, "x")]), Ok((shard(1, 2), Source::CommandLine)));
        for var in ALL_VARS {
            assert!(ShardError::Missing { var, hint: "" }.to_string().contains(var));
        }
    }

    #[test]
    fn shards_are_contiguous_blocks_covering_every_light_once() {
        for lights in 0..20 {
            for count in 1..8 {
                let blocks: Vec<std::ops::Range<usize>> =
                    (0..count).map(|index| shard(index, count).lights(lights)).collect();
                assert_eq!(blocks[0].start, 0);
                assert_eq!(blocks[count - 1].end, lights);
                for pair in blocks.windows(2) {
                    assert_eq!(pair[0].end, pair[1].start);
                    assert!(pair[0].len() == pair[1].len() || pair[0].len() == pair[1].len() + 1);
                }
            }
        }
        assert_eq!(shard(1, 3).lights(7), 3..5);
    }

    #[test]
    fn the_provenance_holds_the_lights_the_shard_bakes() {
        let lights: Vec<shadow_volume::Light> =
            (0..11).map(|k| shadow_volume::Light::point(glam::Vec3::new(k as f32, 1.0, 0.0)).unwrap()).collect();
        for count in 1..14 {
            for index in 0..count {
                for n in [0, 1, 5, 11] {
                    let whole = Provenance::new(1, &lights[..n], 2, 1);
                    let p = shard(index, count).of(whole).unwrap();
                    let block = shard(index, count).lights(n);
                    assert_eq!(p.lights(), block.start as u32..block.end as u32, "{index}/{count} of {n}");
                }
            }
        }
    }

    #[test]
    fn placeholder_is_replaced_by_the_index() {
        let path = Path::new("out/bake-{shard}.svol");
        assert!(has_placeholder(path) && !has_placeholder(Path::new("bake.svol")));
        assert_eq!(shard(3, 4).path(path), PathBuf::from("out/bake-3.svol"));
    }
}
