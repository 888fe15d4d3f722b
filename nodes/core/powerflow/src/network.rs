//! The network: parsing and validation of `case14.json`-schema files.

use std::fmt;
use std::path::Path;
use std::sync::OnceLock;

use serde::Deserialize;

/// The `format` string every network file must carry.
pub const NETWORK_FORMAT: &str = "ieee14-grid2op-pu-v1";

/// The embedded IEEE 14-bus network (`data/case14.json`).
pub const IEEE14_JSON: &str = include_str!("../data/case14.json");

/// Loads listed under a bus must sum to the bus's `pd_pu`/`qd_pu` within this (pu).
const LOAD_SUM_TOL_PU: f64 = 1e-6;

/// What went wrong reading a network file, and where (`origin` is the file name or a label).
///
/// Displays as `"{origin}: {kind}"`, e.g.
/// `case14.json: branches[3].to = 17: bus id out of range 0..14`.
#[derive(Debug, thiserror::Error)]
#[error("{origin}: {kind}")]
pub struct NetworkError {
    /// File name or label of the text that was parsed.
    pub origin: String,
    /// What is wrong.
    pub kind: NetworkErrorKind,
}

/// The individual network-file problems. Field paths are JSON paths such as `branches[3].to`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NetworkErrorKind {
    /// The file could not be read.
    #[error("cannot read file: {0}")]
    Io(#[source] std::io::Error),
    /// Not JSON, or a field is missing or has the wrong type.
    #[error("invalid network JSON at {path}: {message}")]
    Json {
        /// JSON path of the offending value (`.` for the root).
        path: String,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// `format` is not [`NETWORK_FORMAT`].
    #[error("format = {found:?}: expected {expected:?}")]
    Format {
        /// The format string found.
        found: String,
        /// The format string required.
        expected: &'static str,
    },
    /// A list that must not be empty is empty.
    #[error("{field}: must not be empty")]
    Empty {
        /// The list.
        field: &'static str,
    },
    /// An element's `id` differs from its index in the list.
    #[error("{field}.id = {id}: must equal its index {index}")]
    IdMismatch {
        /// The element, e.g. `buses[4]`.
        field: String,
        /// The id found.
        id: i64,
        /// The index (the id it must have).
        index: usize,
    },
    /// A bus reference outside `0..n_bus`.
    #[error("{field} = {value}: bus id out of range 0..{n_bus}")]
    BusOutOfRange {
        /// The field, e.g. `branches[3].to`.
        field: String,
        /// The value found.
        value: i64,
        /// Number of buses.
        n_bus: usize,
    },
    /// A number that is NaN or infinite.
    #[error("{field} = {value}: must be finite")]
    NonFinite {
        /// The field.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A number outside its allowed range.
    #[error("{field} = {value}: {requirement}")]
    OutOfRange {
        /// The field.
        field: String,
        /// The value found.
        value: f64,
        /// What it must satisfy, e.g. `must be > 0`.
        requirement: &'static str,
    },
    /// A branch whose two ends are the same bus.
    #[error("branches[{branch}]: from = to = {bus}: a branch must join two different buses")]
    SelfLoop {
        /// Branch index.
        branch: usize,
        /// The bus.
        bus: usize,
    },
    /// A branch with r = x = 0.
    #[error("branches[{branch}]: r_pu = x_pu = 0: zero series impedance")]
    ZeroImpedance {
        /// Branch index.
        branch: usize,
    },
    /// Not exactly one generator has `slack: true`.
    #[error("generators: {count} have slack = true, expected exactly 1")]
    SlackGeneratorCount {
        /// How many slack generators were found.
        count: usize,
    },
    /// The slack generator is not on `slack_bus`.
    #[error(
        "generators[{gen_id}].bus = {bus}: the slack generator must be on slack_bus = {slack_bus}"
    )]
    SlackGeneratorBus {
        /// The slack generator.
        gen_id: usize,
        /// Its bus.
        bus: usize,
        /// The declared slack bus.
        slack_bus: usize,
    },
    /// `qmin_pu > qmax_pu`.
    #[error("generators[{gen_id}]: qmin_pu = {qmin} > qmax_pu = {qmax}")]
    QLimitsInverted {
        /// The generator.
        gen_id: usize,
        /// Its Qmin (pu).
        qmin: f64,
        /// Its Qmax (pu).
        qmax: f64,
    },
    /// A bus `type` that is not `slack`, `PV` or `PQ`.
    #[error("buses[{bus}].type = {found:?}: expected \"slack\", \"PV\" or \"PQ\"")]
    UnknownBusType {
        /// The bus.
        bus: usize,
        /// The type string found.
        found: String,
    },
    /// A bus `type` that contradicts its generators (slack bus = slack, bus with generators = PV,
    /// bus without = PQ).
    #[error("buses[{bus}].type = {found}: expected {expected} ({reason})")]
    BusTypeMismatch {
        /// The bus.
        bus: usize,
        /// Declared type.
        found: BusKind,
        /// Type implied by the generators and `slack_bus`.
        expected: BusKind,
        /// Why.
        reason: &'static str,
    },
    /// A bus's `pd_pu`/`qd_pu` differs from the sum of the loads on it.
    #[error("buses[{bus}].{field} = {bus_value} but the loads on bus {bus} sum to {loads_sum}")]
    LoadSumMismatch {
        /// The bus.
        bus: usize,
        /// `pd_pu` or `qd_pu`.
        field: &'static str,
        /// The bus's value.
        bus_value: f64,
        /// Sum of `loads[].pd_pu` (or `qd_pu`) on that bus.
        loads_sum: f64,
    },
    /// A bus with no path of branches to the slack bus.
    #[error("bus {bus} is not connected to the slack bus {slack_bus}")]
    Islanded {
        /// The isolated bus.
        bus: usize,
        /// The slack bus.
        slack_bus: usize,
    },
}

/// Bus type as declared in the file (the solver may turn PV buses into PQ when Q limits bind).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BusKind {
    /// Reference bus: fixed |V| and angle 0, takes the power balance.
    Slack,
    /// Voltage-controlled bus: fixed P and |V|.
    Pv,
    /// Load bus: fixed P and Q.
    Pq,
}

impl fmt::Display for BusKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BusKind::Slack => "slack",
            BusKind::Pv => "PV",
            BusKind::Pq => "PQ",
        })
    }
}

/// Branch kind (informational; both use the same pi model).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BranchKind {
    /// An overhead line or cable.
    Line,
    /// A transformer (off-nominal tap on the from side).
    Transformer,
}

/// One bus (all quantities per unit on `base_mva`).
#[derive(Debug, Clone, PartialEq)]
pub struct Bus {
    /// 0-based id (= index).
    pub id: usize,
    /// IEEE bus number (id + 1 in case14.json).
    pub ieee_number: i64,
    /// Declared type.
    pub kind: BusKind,
    /// Base-case active load (sum of the loads on the bus).
    pub pd_pu: f64,
    /// Base-case reactive load.
    pub qd_pu: f64,
    /// Shunt conductance at 1 pu.
    pub gs_pu: f64,
    /// Shunt susceptance at 1 pu (> 0 capacitive).
    pub bs_pu: f64,
    /// Voltage limits (informational; the power flow does not enforce them).
    pub vmin_pu: f64,
    /// Upper voltage limit (informational).
    pub vmax_pu: f64,
    /// Base voltage, kV (informational).
    pub base_kv: f64,
}

/// One branch (pi model, ideal transformer on the from side).
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// 0-based id (= index).
    pub id: usize,
    /// Line or transformer.
    pub kind: BranchKind,
    /// From bus (tap side).
    pub from: usize,
    /// To bus.
    pub to: usize,
    /// Series resistance.
    pub r_pu: f64,
    /// Series reactance.
    pub x_pu: f64,
    /// Total line-charging susceptance (half at each end).
    pub b_pu: f64,
    /// Off-nominal tap ratio at the from side (1 for lines).
    pub tap: f64,
    /// Phase shift, degrees.
    pub shift_deg: f64,
}

/// One generator.
#[derive(Debug, Clone, PartialEq)]
pub struct Generator {
    /// 0-based id (= index = Grid2Op gen id).
    pub id: usize,
    /// Name, e.g. `gen_1_0`.
    pub name: String,
    /// Bus it is connected to.
    pub bus: usize,
    /// Whether this is the slack generator.
    pub slack: bool,
    /// Base-case active power (ignored for the slack).
    pub pg_pu: f64,
    /// Reactive lower limit.
    pub qmin_pu: f64,
    /// Reactive upper limit.
    pub qmax_pu: f64,
    /// Base-case voltage setpoint.
    pub vg_pu: f64,
    /// Active upper limit (informational; `None` for the slack).
    pub pmax_pu: Option<f64>,
}

/// One load.
#[derive(Debug, Clone, PartialEq)]
pub struct Load {
    /// 0-based id (= index = Grid2Op load id).
    pub id: usize,
    /// Name, e.g. `load_1_0`.
    pub name: String,
    /// Bus it is connected to.
    pub bus: usize,
    /// Base-case active power.
    pub pd_pu: f64,
    /// Base-case reactive power.
    pub qd_pu: f64,
}

/// A validated network (see the crate docs for the rules).
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    name: String,
    base_mva: f64,
    f_hz: f64,
    slack_bus: usize,
    slack_gen: usize,
    buses: Vec<Bus>,
    branches: Vec<Branch>,
    generators: Vec<Generator>,
    loads: Vec<Load>,
    /// Generator ids per bus.
    bus_gens: Vec<Vec<usize>>,
}

// ---- raw serde layer ------------------------------------------------------------------------

#[derive(Deserialize)]
struct RawNetwork {
    format: String,
    #[serde(default)]
    name: String,
    base_mva: f64,
    #[serde(default)]
    f_hz: Option<f64>,
    slack_bus: i64,
    buses: Vec<RawBus>,
    branches: Vec<RawBranch>,
    generators: Vec<RawGen>,
    loads: Vec<RawLoad>,
}

#[derive(Deserialize)]
struct RawBus {
    id: i64,
    #[serde(default)]
    ieee_number: Option<i64>,
    #[serde(rename = "type")]
    kind: String,
    pd_pu: f64,
    qd_pu: f64,
    gs_pu: f64,
    bs_pu: f64,
    vmin_pu: f64,
    vmax_pu: f64,
    base_kv: f64,
}

#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawBranchKind {
    Line,
    Transformer,
}

#[derive(Deserialize)]
struct RawBranch {
    id: i64,
    kind: RawBranchKind,
    from: i64,
    to: i64,
    r_pu: f64,
    x_pu: f64,
    b_pu: f64,
    tap: f64,
    shift_deg: f64,
}

#[derive(Deserialize)]
struct RawGen {
    id: i64,
    #[serde(default)]
    name: String,
    bus: i64,
    slack: bool,
    pg_pu: f64,
    qmin_pu: f64,
    qmax_pu: f64,
    vg_pu: f64,
    #[serde(default)]
    pmax_pu: Option<f64>,
}

#[derive(Deserialize)]
struct RawLoad {
    id: i64,
    #[serde(default)]
    name: String,
    bus: i64,
    pd_pu: f64,
    qd_pu: f64,
}

fn finite(field: impl FnOnce() -> String, value: f64) -> Result<f64, NetworkErrorKind> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NetworkErrorKind::NonFinite {
            field: field(),
            value,
        })
    }
}

fn positive(field: impl FnOnce() -> String, value: f64) -> Result<f64, NetworkErrorKind> {
    if value.is_nan() || value <= 0.0 || value.is_infinite() {
        Err(NetworkErrorKind::OutOfRange {
            field: field(),
            value,
            requirement: "must be finite and > 0",
        })
    } else {
        Ok(value)
    }
}

fn bus_index(
    field: impl FnOnce() -> String,
    value: i64,
    n_bus: usize,
) -> Result<usize, NetworkErrorKind> {
    match usize::try_from(value) {
        Ok(v) if v < n_bus => Ok(v),
        _ => Err(NetworkErrorKind::BusOutOfRange {
            field: field(),
            value,
            n_bus,
        }),
    }
}

fn check_id(
    field: impl FnOnce() -> String,
    id: i64,
    index: usize,
) -> Result<usize, NetworkErrorKind> {
    if usize::try_from(id).ok() == Some(index) {
        Ok(index)
    } else {
        Err(NetworkErrorKind::IdMismatch {
            field: field(),
            id,
            index,
        })
    }
}

impl Network {
    /// The embedded IEEE 14-bus case (`data/case14.json`), parsed once and cloned.
    pub fn ieee14() -> Network {
        static NET: OnceLock<Network> = OnceLock::new();
        NET.get_or_init(|| {
            Network::from_json_str_named("case14.json", IEEE14_JSON)
                .expect("internal bug: the embedded data/case14.json must be valid (tested)")
        })
        .clone()
    }

    /// Parses and validates a network in the `case14.json` schema (errors say `network JSON: ...`).
    pub fn from_json_str(json: &str) -> Result<Network, NetworkError> {
        Network::from_json_str_named("network JSON", json)
    }

    /// Like [`Network::from_json_str`], with `origin` (e.g. a file name) leading every error message.
    pub fn from_json_str_named(origin: &str, json: &str) -> Result<Network, NetworkError> {
        Network::parse(json).map_err(|kind| NetworkError {
            origin: origin.to_owned(),
            kind,
        })
    }

    /// Reads, parses and validates a network file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Network, NetworkError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| NetworkError {
            origin: origin.clone(),
            kind: NetworkErrorKind::Io(e),
        })?;
        Network::from_json_str_named(&origin, &text)
    }

    fn parse(json: &str) -> Result<Network, NetworkErrorKind> {
        let de = &mut serde_json::Deserializer::from_str(json);
        let raw: RawNetwork = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            NetworkErrorKind::Json {
                path,
                message: e.into_inner().to_string(),
            }
        })?;
        Network::validate(raw)
    }

    fn validate(raw: RawNetwork) -> Result<Network, NetworkErrorKind> {
        if raw.format != NETWORK_FORMAT {
            return Err(NetworkErrorKind::Format {
                found: raw.format,
                expected: NETWORK_FORMAT,
            });
        }
        let base_mva = positive(|| "base_mva".into(), raw.base_mva)?;
        let f_hz = match raw.f_hz {
            Some(f) => finite(|| "f_hz".into(), f)?,
            None => 50.0,
        };
        if raw.buses.is_empty() {
            return Err(NetworkErrorKind::Empty { field: "buses" });
        }
        let n_bus = raw.buses.len();
        let slack_bus = bus_index(|| "slack_bus".into(), raw.slack_bus, n_bus)?;

        let mut buses = Vec::with_capacity(n_bus);
        for (i, b) in raw.buses.into_iter().enumerate() {
            let id = check_id(|| format!("buses[{i}]"), b.id, i)?;
            let kind = match b.kind.as_str() {
                "slack" => BusKind::Slack,
                "PV" => BusKind::Pv,
                "PQ" => BusKind::Pq,
                _ => {
                    return Err(NetworkErrorKind::UnknownBusType {
                        bus: i,
                        found: b.kind,
                    });
                }
            };
            let f = |name: &'static str| move || format!("buses[{i}].{name}");
            buses.push(Bus {
                id,
                ieee_number: b.ieee_number.unwrap_or(i as i64 + 1),
                kind,
                pd_pu: finite(f("pd_pu"), b.pd_pu)?,
                qd_pu: finite(f("qd_pu"), b.qd_pu)?,
                gs_pu: finite(f("gs_pu"), b.gs_pu)?,
                bs_pu: finite(f("bs_pu"), b.bs_pu)?,
                vmin_pu: finite(f("vmin_pu"), b.vmin_pu)?,
                vmax_pu: finite(f("vmax_pu"), b.vmax_pu)?,
                base_kv: finite(f("base_kv"), b.base_kv)?,
            });
        }

        let mut branches = Vec::with_capacity(raw.branches.len());
        for (i, br) in raw.branches.into_iter().enumerate() {
            let id = check_id(|| format!("branches[{i}]"), br.id, i)?;
            let f = |name: &'static str| move || format!("branches[{i}].{name}");
            let from = bus_index(f("from"), br.from, n_bus)?;
            let to = bus_index(f("to"), br.to, n_bus)?;
            if from == to {
                return Err(NetworkErrorKind::SelfLoop {
                    branch: i,
                    bus: from,
                });
            }
            let r_pu = finite(f("r_pu"), br.r_pu)?;
            let x_pu = finite(f("x_pu"), br.x_pu)?;
            if r_pu == 0.0 && x_pu == 0.0 {
                return Err(NetworkErrorKind::ZeroImpedance { branch: i });
            }
            branches.push(Branch {
                id,
                kind: match br.kind {
                    RawBranchKind::Line => BranchKind::Line,
                    RawBranchKind::Transformer => BranchKind::Transformer,
                },
                from,
                to,
                r_pu,
                x_pu,
                b_pu: finite(f("b_pu"), br.b_pu)?,
                tap: positive(f("tap"), br.tap)?,
                shift_deg: finite(f("shift_deg"), br.shift_deg)?,
            });
        }

        if raw.generators.is_empty() {
            return Err(NetworkErrorKind::Empty {
                field: "generators",
            });
        }
        let mut generators = Vec::with_capacity(raw.generators.len());
        for (i, g) in raw.generators.into_iter().enumerate() {
            let id = check_id(|| format!("generators[{i}]"), g.id, i)?;
            let f = |name: &'static str| move || format!("generators[{i}].{name}");
            let bus = bus_index(f("bus"), g.bus, n_bus)?;
            let qmin_pu = finite(f("qmin_pu"), g.qmin_pu)?;
            let qmax_pu = finite(f("qmax_pu"), g.qmax_pu)?;
            if qmin_pu > qmax_pu {
                return Err(NetworkErrorKind::QLimitsInverted {
                    gen_id: i,
                    qmin: qmin_pu,
                    qmax: qmax_pu,
                });
            }
            let pmax_pu = match g.pmax_pu {
                Some(p) => Some(finite(f("pmax_pu"), p)?),
                None => None,
            };
            generators.push(Generator {
                id,
                name: g.name,
                bus,
                slack: g.slack,
                pg_pu: finite(f("pg_pu"), g.pg_pu)?,
                qmin_pu,
                qmax_pu,
                vg_pu: positive(f("vg_pu"), g.vg_pu)?,
                pmax_pu,
            });
        }
        let slack_gens: Vec<usize> = generators
            .iter()
            .filter(|g| g.slack)
            .map(|g| g.id)
            .collect();
        if slack_gens.len() != 1 {
            return Err(NetworkErrorKind::SlackGeneratorCount {
                count: slack_gens.len(),
            });
        }
        let slack_gen = slack_gens[0];
        if generators[slack_gen].bus != slack_bus {
            return Err(NetworkErrorKind::SlackGeneratorBus {
                gen_id: slack_gen,
                bus: generators[slack_gen].bus,
                slack_bus,
            });
        }

        let mut loads = Vec::with_capacity(raw.loads.len());
        for (i, l) in raw.loads.into_iter().enumerate() {
            let id = check_id(|| format!("loads[{i}]"), l.id, i)?;
            let f = |name: &'static str| move || format!("loads[{i}].{name}");
            loads.push(Load {
                id,
                name: l.name,
                bus: bus_index(f("bus"), l.bus, n_bus)?,
                pd_pu: finite(f("pd_pu"), l.pd_pu)?,
                qd_pu: finite(f("qd_pu"), l.qd_pu)?,
            });
        }

        let mut bus_gens = vec![Vec::new(); n_bus];
        for g in &generators {
            bus_gens[g.bus].push(g.id);
        }
        for (i, bus) in buses.iter().enumerate() {
            let (expected, reason) = if i == slack_bus {
                (BusKind::Slack, "it is slack_bus")
            } else if bus_gens[i].is_empty() {
                (BusKind::Pq, "no generator is connected to it")
            } else {
                (BusKind::Pv, "a non-slack generator is connected to it")
            };
            if bus.kind != expected {
                return Err(NetworkErrorKind::BusTypeMismatch {
                    bus: i,
                    found: bus.kind,
                    expected,
                    reason,
                });
            }
        }
        // The bus loads drive the base case; the load list must agree with them.
        let mut sum_p = vec![0.0; n_bus];
        let mut sum_q = vec![0.0; n_bus];
        for l in &loads {
            sum_p[l.bus] += l.pd_pu;
            sum_q[l.bus] += l.qd_pu;
        }
        for (i, bus) in buses.iter().enumerate() {
            for (field, bus_value, loads_sum) in [
                ("pd_pu", bus.pd_pu, sum_p[i]),
                ("qd_pu", bus.qd_pu, sum_q[i]),
            ] {
                if (bus_value - loads_sum).abs() > LOAD_SUM_TOL_PU {
                    return Err(NetworkErrorKind::LoadSumMismatch {
                        bus: i,
                        field,
                        bus_value,
                        loads_sum,
                    });
                }
            }
        }
        // Connectivity: every bus must reach the slack through branches.
        let mut adj = vec![Vec::new(); n_bus];
        for br in &branches {
            adj[br.from].push(br.to);
            adj[br.to].push(br.from);
        }
        let mut seen = vec![false; n_bus];
        let mut stack = vec![slack_bus];
        seen[slack_bus] = true;
        while let Some(b) = stack.pop() {
            for &k in &adj[b] {
                if !seen[k] {
                    seen[k] = true;
                    stack.push(k);
                }
            }
        }
        if let Some(bus) = seen.iter().position(|s| !s) {
            return Err(NetworkErrorKind::Islanded { bus, slack_bus });
        }

        Ok(Network {
            name: raw.name,
            base_mva,
            f_hz,
            slack_bus,
            slack_gen,
            buses,
            branches,
            generators,
            loads,
            bus_gens,
        })
    }

    /// Name from the file.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Number of buses.
    pub fn n_bus(&self) -> usize {
        self.buses.len()
    }
    /// Number of generators (the slack included).
    pub fn n_gen(&self) -> usize {
        self.generators.len()
    }
    /// Number of branches.
    pub fn n_branch(&self) -> usize {
        self.branches.len()
    }
    /// Number of loads.
    pub fn n_load(&self) -> usize {
        self.loads.len()
    }
    /// System base, MVA.
    pub fn base_mva(&self) -> f64 {
        self.base_mva
    }
    /// Nominal frequency (informational).
    pub fn f_hz(&self) -> f64 {
        self.f_hz
    }
    /// Buses, index = id.
    pub fn buses(&self) -> &[Bus] {
        &self.buses
    }
    /// Branches, index = id.
    pub fn branches(&self) -> &[Branch] {
        &self.branches
    }
    /// Generators, index = id.
    pub fn generators(&self) -> &[Generator] {
        &self.generators
    }
    /// Loads, index = id.
    pub fn loads(&self) -> &[Load] {
        &self.loads
    }
    /// The reference bus.
    pub fn slack_bus(&self) -> usize {
        self.slack_bus
    }
    /// The slack generator's id.
    pub fn slack_gen(&self) -> usize {
        self.slack_gen
    }
    /// Ids of the generators on `bus` (empty for an out-of-range bus).
    pub fn gens_at_bus(&self, bus: usize) -> &[usize] {
        self.bus_gens.get(bus).map_or(&[], Vec::as_slice)
    }
    /// Base-case total active load, pu.
    pub fn total_pd_pu(&self) -> f64 {
        self.buses.iter().map(|b| b.pd_pu).sum()
    }
    /// Base-case total reactive load, pu.
    pub fn total_qd_pu(&self) -> f64 {
        self.buses.iter().map(|b| b.qd_pu).sum()
    }
    /// The base case as solver inputs (bus loads, generator P and setpoints from the file).
    pub fn base_injections(&self) -> crate::Injections {
        crate::Injections {
            pd_pu: self.buses.iter().map(|b| b.pd_pu).collect(),
            qd_pu: self.buses.iter().map(|b| b.qd_pu).collect(),
            pg_pu: self.generators.iter().map(|g| g.pg_pu).collect(),
            vg_pu: self.generators.iter().map(|g| g.vg_pu).collect(),
        }
    }
}
