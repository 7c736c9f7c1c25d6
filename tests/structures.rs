//! Structures in a scene: a rock resting on a 0.3 m ledge is grasped off its top by the
//! scripted expert (the physics of resting, pushing and colliding are the simulator's tests).

mod common;

/// `experiments/grasping_ledge_expert.yaml`: 20 episodes of the expert at base speed. At least
/// 18 grasp the rock, and in every trial the vehicle stays above the ledge's top (its centre
/// never below 0.3 m): the rock was taken off the ledge, not off the floor.
#[test]
fn the_expert_grasps_a_rock_off_a_ledge() {
    let query = "SELECT count(*), sum(success = 1), \
                 (SELECT count(*) FROM (SELECT trial_id FROM aquabot_telemetry GROUP BY trial_id HAVING min(z_m) > 0.3)) \
                 FROM trial_summary";
    let csv = common::run_and_query("experiments/grasping_ledge_expert.yaml", &[], query);
    let row: Vec<usize> = csv.lines().nth(1).unwrap().split(',').map(|v| v.trim().parse().unwrap()).collect();
    let (trials, grasped, above) = (row[0], row[1], row[2]);
    assert_eq!(trials, 20, "{csv}");
    assert!(grasped >= 18, "the expert grasped {grasped} of 20 off the ledge: {csv}");
    assert_eq!(above, 20, "trials whose vehicle stayed above the ledge: {csv}");
}
