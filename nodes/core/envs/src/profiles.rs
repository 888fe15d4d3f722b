//! Daily load and generation profiles (Grid2Op chronics, 288 five-minute steps per day).
//!
//! 69 days ship inside the binary (`data/grid/profiles/`, provenance in `data/grid/README.md`);
//! any CSV with the same columns can be loaded from a file. Columns: `step`, `datetime`,
//! `load{i}_p_mw`, `load{i}_q_mvar` (i = load id of case14.json), `gen{j}_p_mw` (j = generator
//! id). The last [`EVAL_DAYS`] days of `index.csv` are reserved for evaluation (SPEC §1.2).

use std::path::Path;
use std::sync::OnceLock;

include!(concat!(env!("OUT_DIR"), "/profiles_embedded.rs"));

/// Days at the end of the index reserved for evaluation.
pub const EVAL_DAYS: usize = 14;

/// One day of loads and generator set-points.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// File name (or path) it came from.
    pub name: String,
    /// Active load per step and load (MW).
    pub load_p_mw: Vec<Vec<f64>>,
    /// Reactive load per step and load (MVAr).
    pub load_q_mvar: Vec<Vec<f64>>,
    /// Active generation per step and generator (MW; the slack's value is ignored).
    pub gen_p_mw: Vec<Vec<f64>>,
}

impl Profile {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.load_p_mw.len()
    }

    /// True when the profile has no rows.
    pub fn is_empty(&self) -> bool {
        self.load_p_mw.is_empty()
    }

    /// Parses a profile CSV, checking that it has `n_load` loads and `n_gen` generators.
    pub fn parse(
        name: &str,
        text: &str,
        n_load: usize,
        n_gen: usize,
    ) -> Result<Self, ProfileError> {
        let err = |line: usize, message: String| ProfileError::Format {
            name: name.to_string(),
            line,
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or_else(|| err(1, "empty file".into()))?;
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |c: &str| {
            cols.iter()
                .position(|h| *h == c)
                .ok_or_else(|| err(1, format!("missing column `{c}`")))
        };
        let p_idx = (0..n_load)
            .map(|i| find(&format!("load{i}_p_mw")))
            .collect::<Result<Vec<_>, _>>()?;
        let q_idx = (0..n_load)
            .map(|i| find(&format!("load{i}_q_mvar")))
            .collect::<Result<Vec<_>, _>>()?;
        let g_idx = (0..n_gen)
            .map(|i| find(&format!("gen{i}_p_mw")))
            .collect::<Result<Vec<_>, _>>()?;
        let mut profile = Profile {
            name: name.to_string(),
            load_p_mw: Vec::new(),
            load_q_mvar: Vec::new(),
            gen_p_mw: Vec::new(),
        };
        for (ln, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != cols.len() {
                return Err(err(
                    ln + 1,
                    format!("expected {} fields, got {}", cols.len(), fields.len()),
                ));
            }
            let num = |i: usize| -> Result<f64, ProfileError> {
                let v: f64 = fields[i].parse().map_err(|_| {
                    err(
                        ln + 1,
                        format!("column `{}` = `{}`: not a number", cols[i], fields[i]),
                    )
                })?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(err(
                        ln + 1,
                        format!("column `{}` = {v}: must be finite", cols[i]),
                    ))
                }
            };
            profile
                .load_p_mw
                .push(p_idx.iter().map(|&i| num(i)).collect::<Result<_, _>>()?);
            profile
                .load_q_mvar
                .push(q_idx.iter().map(|&i| num(i)).collect::<Result<_, _>>()?);
            profile
                .gen_p_mw
                .push(g_idx.iter().map(|&i| num(i)).collect::<Result<_, _>>()?);
        }
        if profile.is_empty() {
            return Err(err(2, "no data rows".into()));
        }
        Ok(profile)
    }

    /// Loads a profile from a CSV file.
    pub fn from_file(path: &Path, n_load: usize, n_gen: usize) -> Result<Self, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|e| ProfileError::Io {
            name: path.display().to_string(),
            message: e.to_string(),
        })?;
        Profile::parse(&path.display().to_string(), &text, n_load, n_gen)
    }

    /// A profile by embedded name (`realistic_000_d18.csv`, with or without `.csv`) or by path.
    pub fn resolve(name_or_path: &str, n_load: usize, n_gen: usize) -> Result<Self, ProfileError> {
        let file = if name_or_path.ends_with(".csv") {
            name_or_path.to_string()
        } else {
            format!("{name_or_path}.csv")
        };
        if let Some((_, text)) = EMBEDDED.iter().find(|(n, _)| *n == file) {
            return Profile::parse(&file, text, n_load, n_gen);
        }
        let path = Path::new(name_or_path);
        if path.exists() {
            return Profile::from_file(path, n_load, n_gen);
        }
        Err(ProfileError::Unknown(name_or_path.to_string()))
    }
}

/// Errors reading profiles.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// Cannot read the file.
    #[error("{name}: cannot read: {message}")]
    Io {
        /// File.
        name: String,
        /// OS error.
        message: String,
    },
    /// Malformed CSV.
    #[error("{name}:{line}: {message}")]
    Format {
        /// File.
        name: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Neither an embedded profile nor an existing file.
    #[error("profile `{0}`: neither a shipped profile (see `radar grid profiles`) nor a file")]
    Unknown(String),
}

/// Names of the embedded profiles in index order.
pub fn embedded_names() -> impl Iterator<Item = &'static str> {
    EMBEDDED.iter().map(|(n, _)| *n)
}

/// The embedded days parsed once for the 14-bus layout (11 loads, 6 generators).
pub fn embedded_case14() -> &'static [Profile] {
    static CACHE: OnceLock<Vec<Profile>> = OnceLock::new();
    CACHE.get_or_init(|| {
        EMBEDDED
            .iter()
            .map(|(name, text)| {
                Profile::parse(name, text, 11, 6)
                    .unwrap_or_else(|e| panic!("internal bug: shipped profile is malformed: {e}"))
            })
            .collect()
    })
}

/// Which days an environment draws from (SPEC §1.2: training and evaluation are disjoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DaySet {
    /// All but the last [`EVAL_DAYS`] days.
    Train,
    /// The last [`EVAL_DAYS`] days.
    Eval,
    /// Every day.
    All,
}

impl DaySet {
    /// Indices into [`embedded_case14`] of this set.
    pub fn indices(self) -> std::ops::Range<usize> {
        let n = EMBEDDED.len();
        match self {
            DaySet::Train => 0..n - EVAL_DAYS,
            DaySet::Eval => n - EVAL_DAYS..n,
            DaySet::All => 0..n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ships_69_days_of_288_steps() {
        let days = embedded_case14();
        assert_eq!(days.len(), 69);
        assert!(days.iter().all(|d| d.len() == 288));
        assert_eq!(
            DaySet::Train.indices().len() + DaySet::Eval.indices().len(),
            69
        );
        assert_eq!(days[0].name, "sandbox_0000_d01.csv");
        // First row of sandbox_0000_d01.csv: load0 = 22 MW / 15.7 MVAr, gen0 = 73.2 MW.
        assert_eq!(days[0].load_p_mw[0][0], 22.0);
        assert_eq!(days[0].load_q_mvar[0][0], 15.7);
        assert_eq!(days[0].gen_p_mw[0][0], 73.2);
    }

    #[test]
    fn malformed_csv_names_line_and_column() {
        let e = Profile::parse("x.csv", "step,load0_p_mw\n0,1\n", 1, 1).unwrap_err();
        assert!(
            e.to_string().contains("missing column `load0_q_mvar`"),
            "{e}"
        );
        let text = "load0_p_mw,load0_q_mvar,gen0_p_mw\n1,2,3\n1,abc,3\n";
        let e = Profile::parse("x.csv", text, 1, 1).unwrap_err().to_string();
        assert_eq!(e, "x.csv:3: column `load0_q_mvar` = `abc`: not a number");
        let e = Profile::parse("x.csv", "load0_p_mw,load0_q_mvar,gen0_p_mw\n1,2\n", 1, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected 3 fields, got 2"), "{e}");
        assert!(matches!(
            Profile::resolve("nope", 11, 6),
            Err(ProfileError::Unknown(_))
        ));
    }
}
