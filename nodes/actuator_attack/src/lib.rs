//! The `actuator_attack` node: `/radar/cmd/raw` → `/radar/cmd/attacked` and
//! `/radar/attack/actuator`. The stage, parameters and seeding are those of
//! `radar_attack_stage` (the same parameters for both nodes; only the one whose target
//! matches perturbs). The attacked command holds the saturated action plus ξ, which the plant
//! applies (and saturates) as is — the same numbers as `Env::step(action, Some(ξ))`.

pub use radar_attack_stage::{
    AttackStage, EXIT_ATTACK, EXIT_STARTUP, Params, run_stage, stage_from_params,
};
use radar_attacks::Target;
use radar_msgs::topics;
use radar_node_runtime::{Node, RuntimeError};

/// The actuator node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    run_stage(
        node,
        Target::Actuator,
        topics::CMD_RAW,
        topics::CMD_ATTACKED,
        topics::ATTACK_ACTUATOR,
        AttackStage::on_command,
        |_, _| None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_attacks::{AttackKind, AttackSpec};
    use radar_envs::{AnyEnv, Env, EnvKind};
    use radar_msgs::Command;

    #[test]
    fn actuator_ou_adds_projected_noise_to_the_saturated_action() {
        let env = AnyEnv::with_defaults(EnvKind::LaneKeeping);
        let spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Ou);
        let mut s = AttackStage::new(&spec, env.spec(), Target::Actuator, 4).expect("valid");
        let hi = env.spec().action_high[0];
        let cmd = Command {
            values: vec![10.0 * hi],
            ..Command::default()
        };
        let (c, p) = s.on_command(&cmd).expect("first");
        assert!(c.attacked);
        assert_eq!(p.target, "actuator");
        assert_eq!(p.kind, "ou");
        assert_eq!(c.values[0], hi + p.values[0]);
        assert!(p.values[0].abs() <= spec.epsilon + 1e-12);
    }
}
