//! The simulated robot end to end: the paper's data protocol and the realism check of its
//! camera (paper §3.2): on random-policy frames, PC1 of the processed images follows the
//! distance to the wall ahead, PC2 the lighting level, and neither the angle to the wall.
use pp_envs::create::{Action, RealismReport, SimCreate, collect_with_recovery};
use pp_envs::{Env, check_env, uniform_random};

#[test]
fn the_simulated_robot_is_a_well_behaved_env() {
    check_env(&mut SimCreate::new()).unwrap();
}

#[test]
fn realism_pc1_follows_the_wall_and_pc2_the_lighting() {
    // 2000 frames keep this test at a few seconds; the example measures 6000 (PC1-distance
    // 0.95, PC2-lighting 0.98 there).
    let report = RealismReport::collect(&mut SimCreate::new(), 2000, 7).unwrap();
    println!("{report}");
    assert!(report.distance[0].abs() >= 0.85, "{report}");
    assert!(report.wall[0].abs() >= 0.8, "{report}");
    assert!(report.lighting[1].abs() >= 0.9, "{report}");
    assert!(report.angle.iter().all(|c| c.abs() < 0.3), "{report}");
    assert!(report.passes());
}

#[test]
fn the_protocol_turns_around_after_collisions_and_is_seeded() {
    let run = |seed| {
        collect_with_recovery(&mut SimCreate::new(), 400, seed, uniform_random(3).unwrap(), |r| r.pose().unwrap())
            .unwrap()
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a.transitions.actions(), b.transitions.actions());
    assert_eq!(a.transitions.states(), b.transitions.states());
    assert_ne!(a.transitions.actions(), c.transitions.actions());
    let t = &a.transitions;
    assert_eq!(t.terminal().iter().filter(|&&x| x).count(), a.collisions);
    assert!(a.collisions >= 3, "{}", a.collisions);
    for i in 0..t.len() {
        let reward = t.rewards()[i];
        let forward = t.actions()[i] == Action::Forward.id();
        assert_eq!(reward, if forward && !t.terminal()[i] { 1.0 } else { 0.0 });
        if t.terminal()[i] && i + 1 < t.len() {
            // Turned about in place.
            let (p, q) = (a.next_states[i], a.states[i + 1]);
            assert_eq!((p.x, p.y), (q.x, q.y));
            let turn = pp_envs::create::wrap_angle(q.heading - p.heading);
            assert!((turn.abs() - std::f64::consts::PI).abs() < 0.2, "{turn}");
        }
    }
}

#[test]
fn evaluation_episodes_start_from_random_poses() {
    let mut robot = SimCreate::new();
    let stats = pp_envs::evaluate_policy(&mut robot, 20, 50, 0, |_, _| Action::Forward.id()).unwrap();
    // Driving straight ahead always ends at a wall: the longest free path is the diagonal of
    // the 0.99 m square the centre can be in, 1.40 m, 18 moves and the bump.
    assert!(stats.episodes.iter().all(|e| e.terminated && e.steps <= 20), "{stats:?}");
    assert!(stats.mean_return() > 1.0);
    let _ = robot.true_state().unwrap();
}
