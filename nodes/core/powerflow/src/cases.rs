//! Batch interface behind `radar grid solve --input CASES.json --out SOLUTIONS.json`.
//!
//! Input: the schema of `data/reference_public.json`; only `cases[].id`, `cases[].enforce_q_lims`
//! and `cases[].inputs` (`pd_mw`, `qd_mvar` per bus; `pg_mw`, `vg_pu` per generator; MW and MVAr
//! on the network's `base_mva`) are read, everything else is ignored. Each case is solved from a
//! flat start with [`SolveOptions::default`]'s tolerance and iteration limit.
//!
//! Output: `{"cases": [{"id", "converged", "iterations", "vm_pu", "va_deg", "qg_mvar"}]}` in input
//! order: bus order of the network for `vm_pu`/`va_deg` (degrees, slack 0), generator order for
//! `qg_mvar`; `iterations` is the total over all Q-limit rounds. A case that does not converge is
//! reported with `converged: false` and its last iterate (a non-finite number is written `null`).

use serde::{Deserialize, Serialize};

use crate::network::Network;
use crate::solver::{Injections, PfError, Solution, SolveOptions, Solver, Start};

/// One input case.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CaseInput {
    /// Case id, copied to the output.
    pub id: String,
    /// Whether generator reactive limits are enforced.
    pub enforce_q_lims: bool,
    /// Loads and generator settings.
    pub inputs: CaseInputs,
}

/// Loads and generator settings of one case (MW/MVAr, not per unit).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CaseInputs {
    /// Active load per bus, MW.
    pub pd_mw: Vec<f64>,
    /// Reactive load per bus, MVAr.
    pub qd_mvar: Vec<f64>,
    /// Active output per generator, MW (the slack's entry is ignored).
    pub pg_mw: Vec<f64>,
    /// Voltage setpoint per generator, pu.
    pub vg_pu: Vec<f64>,
}

/// One solved case, as written to the output file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseOutput {
    /// The input case's id.
    pub id: String,
    /// Whether the power flow converged.
    pub converged: bool,
    /// Newton iterations over all Q-limit rounds.
    pub iterations: usize,
    /// Bus voltage magnitudes, pu.
    pub vm_pu: Vec<f64>,
    /// Bus voltage angles, degrees (slack 0).
    pub va_deg: Vec<f64>,
    /// Generator reactive outputs, MVAr.
    pub qg_mvar: Vec<f64>,
}

#[derive(Deserialize)]
struct CasesFile {
    cases: Vec<CaseInput>,
}

#[derive(Serialize)]
struct SolutionsFile<'a> {
    cases: &'a [CaseOutput],
}

/// Why a batch could not be solved. Messages name the case index, its id and the field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CasesError {
    /// Not JSON, a missing field or a value of the wrong type (`path` is e.g.
    /// `cases[2].inputs.pd_mw[3]`; numbers too large for an f64 land here too).
    #[error("cases JSON: {path}: {message}")]
    Json {
        /// JSON path of the offending value (`.` for the root).
        path: String,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// An input array of the wrong length.
    #[error(
        "cases[{index}].inputs.{field}: expected {expected} values, got {actual} (case id {id:?})"
    )]
    Length {
        /// Index of the case in `cases`.
        index: usize,
        /// Its id.
        id: String,
        /// `pd_mw`, `qd_mvar`, `pg_mw` or `vg_pu`.
        field: &'static str,
        /// Buses or generators of the network.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// A NaN or infinite input value (only reachable through [`solve_cases`]: JSON cannot spell
    /// them).
    #[error("cases[{index}].inputs.{field}[{position}] = {value}: must be finite (case id {id:?})")]
    NonFinite {
        /// Index of the case.
        index: usize,
        /// Its id.
        id: String,
        /// The field.
        field: &'static str,
        /// Position in the array.
        position: usize,
        /// The value.
        value: f64,
    },
    /// A voltage setpoint that is not > 0.
    #[error("cases[{index}].inputs.vg_pu[{position}] = {value}: must be > 0 (case id {id:?})")]
    NonPositiveSetpoint {
        /// Index of the case.
        index: usize,
        /// Its id.
        id: String,
        /// Generator.
        position: usize,
        /// The value.
        value: f64,
    },
    /// Any other input the solver refused.
    #[error("cases[{index}] (case id {id:?}): {source}")]
    Solver {
        /// Index of the case.
        index: usize,
        /// Its id.
        id: String,
        /// The solver's error.
        #[source]
        source: PfError,
    },
}

/// Parses the `cases` of an input file (errors carry the JSON path of the bad value).
pub fn parse_cases(input: &str) -> Result<Vec<CaseInput>, CasesError> {
    let de = &mut serde_json::Deserializer::from_str(input);
    let file: CasesFile = serde_path_to_error::deserialize(de).map_err(|e| CasesError::Json {
        path: e.path().to_string(),
        message: e.into_inner().to_string(),
    })?;
    Ok(file.cases)
}

fn check(index: usize, case: &CaseInput, n_bus: usize, n_gen: usize) -> Result<(), CasesError> {
    let i = &case.inputs;
    for (field, values, expected) in [
        ("pd_mw", &i.pd_mw, n_bus),
        ("qd_mvar", &i.qd_mvar, n_bus),
        ("pg_mw", &i.pg_mw, n_gen),
        ("vg_pu", &i.vg_pu, n_gen),
    ] {
        if values.len() != expected {
            return Err(CasesError::Length {
                index,
                id: case.id.clone(),
                field,
                expected,
                actual: values.len(),
            });
        }
        if let Some((position, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CasesError::NonFinite {
                index,
                id: case.id.clone(),
                field,
                position,
                value,
            });
        }
    }
    if let Some((position, &value)) = i.vg_pu.iter().enumerate().find(|(_, v)| **v <= 0.0) {
        return Err(CasesError::NonPositiveSetpoint {
            index,
            id: case.id.clone(),
            position,
            value,
        });
    }
    Ok(())
}

/// Solves every case (flat start each) on `solver`'s network. All cases are checked before any
/// is solved, so an error means nothing was computed.
pub fn solve_cases(
    solver: &mut Solver,
    cases: &[CaseInput],
) -> Result<Vec<CaseOutput>, CasesError> {
    let net = solver.network();
    let (n_bus, n_gen, base) = (net.n_bus(), net.n_gen(), net.base_mva());
    for (index, case) in cases.iter().enumerate() {
        check(index, case, n_bus, n_gen)?;
    }
    let mut inj = Injections {
        pd_pu: Vec::with_capacity(n_bus),
        qd_pu: Vec::with_capacity(n_bus),
        pg_pu: Vec::with_capacity(n_gen),
        vg_pu: Vec::with_capacity(n_gen),
    };
    let mut sol = Solution::default();
    let mut out = Vec::with_capacity(cases.len());
    for (index, case) in cases.iter().enumerate() {
        let i = &case.inputs;
        let to_pu = |dst: &mut Vec<f64>, src: &[f64]| {
            dst.clear();
            dst.extend(src.iter().map(|x| x / base));
        };
        to_pu(&mut inj.pd_pu, &i.pd_mw);
        to_pu(&mut inj.qd_pu, &i.qd_mvar);
        to_pu(&mut inj.pg_pu, &i.pg_mw);
        inj.vg_pu.clear();
        inj.vg_pu.extend_from_slice(&i.vg_pu);
        let opts = SolveOptions {
            enforce_q_lims: case.enforce_q_lims,
            ..SolveOptions::default()
        };
        solver
            .solve_into(&inj, &opts, Start::Flat, &mut sol)
            .map_err(|source| CasesError::Solver {
                index,
                id: case.id.clone(),
                source,
            })?;
        out.push(CaseOutput {
            id: case.id.clone(),
            converged: sol.converged,
            iterations: sol.iterations,
            vm_pu: sol.vm_pu.clone(),
            va_deg: sol.va_deg(),
            qg_mvar: sol.qg_pu.iter().map(|q| q * base).collect(),
        });
    }
    Ok(out)
}

/// Writes solved cases as the output JSON (pretty-printed, with a trailing newline).
pub fn solutions_to_json(cases: &[CaseOutput]) -> String {
    let mut s = serde_json::to_string_pretty(&SolutionsFile { cases })
        .expect("internal bug: serialising plain structs of numbers and strings cannot fail");
    s.push('\n');
    s
}

/// Parses an input file, solves every case on the IEEE 14-bus network and returns the output
/// JSON.
pub fn solve_cases_json(input: &str) -> Result<String, CasesError> {
    solve_cases_json_with(&mut Solver::new(Network::ieee14()), input)
}

/// Like [`solve_cases_json`] on `solver`'s network.
pub fn solve_cases_json_with(solver: &mut Solver, input: &str) -> Result<String, CasesError> {
    let cases = parse_cases(input)?;
    let out = solve_cases(solver, &cases)?;
    Ok(solutions_to_json(&out))
}
