//! The graph's stages without DDS: the sim, the policy and the safety monitor as the node
//! crates run them (each node crate is a short DDS wiring of one of these; the attack stages
//! are `radar-attack-stage`). The trainer node records its episodes through the same stages,
//! so a training bag holds what the live graph would have published. [`diagnostics`] is the
//! `/diagnostics` reporting the policy and safety-monitor nodes share.

pub mod diagnostics;
pub mod monitor;
pub mod policy;
pub mod sim;

pub use monitor::Monitor;
pub use policy::PolicyStage;
pub use sim::{Sim, StepOutput};
