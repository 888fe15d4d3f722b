//! The `sensor_attack` node: `/radar/sensor/raw` → `/radar/sensor/attacked` and
//! `/radar/attack/sensor`. The stage, parameters and seeding are `radar_attack_stage`'s (the
//! same parameters as `actuator_attack`; only the node whose target matches perturbs). The
//! sensor stage also follows `/radar/cmd/attacked`, so a learned attack's plant copy steps
//! with each applied command.

pub use radar_attack_stage::{
    AttackStage, EXIT_ATTACK, EXIT_STARTUP, Params, run_stage, stage_from_params,
};
use radar_attacks::Target;
use radar_msgs::topics;
use radar_node_runtime::{Node, RuntimeError};

/// The sensor node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    run_stage(
        node,
        Target::Sensor,
        topics::SENSOR_RAW,
        topics::SENSOR_ATTACKED,
        topics::ATTACK_SENSOR,
        AttackStage::on_observation,
        AttackStage::on_applied_command,
    )
}
