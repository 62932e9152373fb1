//! `Create` end to end against a simulated robot that speaks the Open Interface over an
//! in-memory transport (on a shared simulated clock, so timed motion costs no real time): a
//! short episode runs, a bump ends it, and silent, short, corrupt or late replies give typed
//! errors, never a hang or a panic.
use pp_envs::create::loopback::{Fault, Loopback};
use pp_envs::create::oi::{Command, Radius};
use pp_envs::create::{Action, Clock, Create, CreateError, CreateParams, ManualClock, Pose, ROBOT_RADIUS, Recover};
use pp_envs::create::{loopback::LoopbackCamera, loopback::LoopbackPort, wrap_angle};
use pp_envs::{Env, EnvError};
use std::time::Duration;

const SIZE: f64 = 1.32;

fn robot_at(pose: Pose) -> (Loopback, Create<LoopbackPort, LoopbackCamera, ManualClock>) {
    let sim = Loopback::new(pose).unwrap();
    let create = Create::with_clock(sim.port(), sim.camera(), sim.clock(), CreateParams::default()).unwrap();
    (sim, create)
}

#[test]
fn a_short_episode_drives_to_the_wall_and_the_bump_ends_it() {
    // 40 cm of free space in front: five moves of 7.5 cm fit, the sixth bumps.
    let start = Pose::new(SIZE - ROBOT_RADIUS - 0.40, 0.66, 0.0);
    let (sim, mut robot) = robot_at(start);
    let obs = robot.reset(None).unwrap();
    assert_eq!(obs.len(), 1200);
    assert_eq!(&sim.commands()[..2], &[Command::Start, Command::Safe]);
    let mut rewards = Vec::new();
    loop {
        let step = robot.step(Action::Forward.id()).unwrap();
        assert_eq!(step.obs.len(), 1200);
        rewards.push(step.reward);
        if step.terminated {
            break;
        }
        assert!((i32::from(robot.odometry().distance_mm) - 75).abs() <= 1, "{:?}", robot.odometry());
        assert!(rewards.len() < 10, "never bumped");
    }
    assert_eq!(rewards, [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]);
    let end = sim.pose();
    // Stopped at the wall (the bumper closes within 2 mm of contact).
    assert!((end.x - (SIZE - ROBOT_RADIUS)).abs() < 0.003, "{end:?}");
    assert!(matches!(robot.step(0), Err(EnvError::NeedsReset)));
    // The robot stopped at the bump and was never left driving.
    let last_drive = sim.commands().into_iter().rev().find(|c| matches!(c, Command::Drive { .. }));
    assert_eq!(last_drive, Some(Command::stop()));
    // Turning about lets it go on, away from the wall.
    robot.recover().unwrap();
    assert!((wrap_angle(sim.pose().heading).abs() - std::f64::consts::PI).abs() < 0.02, "{:?}", sim.pose());
    assert_eq!(robot.step(Action::Forward.id()).unwrap().reward, 1.0);
}

#[test]
fn turns_are_18_degrees_in_place() {
    let (sim, mut robot) = robot_at(Pose::new(0.66, 0.66, 0.0));
    robot.reset(None).unwrap();
    let step = robot.step(Action::Left.id()).unwrap();
    assert_eq!((step.reward, step.terminated), (0.0, false));
    let pose = sim.pose();
    assert!((pose.heading.to_degrees() - 18.0).abs() < 0.5, "{pose:?}");
    assert!((pose.x - 0.66).abs() < 1e-9 && (pose.y - 0.66).abs() < 1e-9);
    assert_eq!(robot.odometry().angle_deg, 18);
    robot.step(Action::Right.id()).unwrap();
    robot.step(Action::Right.id()).unwrap();
    assert!((sim.pose().heading.to_degrees() + 18.0).abs() < 1.0, "{:?}", sim.pose());
    assert!(sim.commands().contains(&Command::Drive { velocity: 100, radius: Radius::TurnRight }));
}

fn fault_error(
    fault: Fault,
    action: Action,
) -> (Loopback, Create<LoopbackPort, LoopbackCamera, ManualClock>, EnvError) {
    let (sim, mut robot) = robot_at(Pose::new(0.5, 0.66, 0.0));
    robot.reset(None).unwrap();
    sim.set_fault(fault);
    let before = sim.clock().now();
    let err = robot.step(action.id()).unwrap_err();
    // Whatever went wrong, the step gave up within a second of (simulated) time.
    assert!(sim.clock().now() - before < Duration::from_secs(1));
    (sim, robot, err)
}

#[test]
fn a_silent_robot_times_out() {
    let (_, mut robot, err) = fault_error(Fault::Silent, Action::Left);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Timeout { expected: 5, .. })), "{err}");
    assert!(matches!(&err, EnvError::Io(e) if e.kind() == std::io::ErrorKind::TimedOut));
    assert!(err.to_string().contains("did not reply"), "{err}");
    // The failed step ended the episode.
    assert!(matches!(robot.step(0), Err(EnvError::NeedsReset)));
}

#[test]
fn a_short_reply_is_reported_as_such() {
    let (_, _, err) = fault_error(Fault::Short, Action::Right);
    assert!(matches!(CreateError::of(&err), Some(CreateError::ShortReply { expected: 5, got: 4, .. })), "{err}");
}

#[test]
fn a_corrupt_reply_is_reported_as_such() {
    let (_, _, err) = fault_error(Fault::Corrupt, Action::Forward);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Corrupt(_))), "{err}");
    assert!(matches!(&err, EnvError::Io(e) if e.kind() == std::io::ErrorKind::InvalidData));
}

#[test]
fn a_late_reply_times_out_and_reset_discards_it() {
    let (sim, mut robot, err) = fault_error(Fault::Late(Duration::from_millis(600)), Action::Left);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Timeout { .. })), "{err}");
    // The late bytes must not be taken for the next reply.
    sim.set_fault(Fault::None);
    sim.clock().sleep(Duration::from_secs(1));
    robot.reset(None).unwrap();
    let heading = sim.pose().heading;
    let step = robot.step(Action::Left.id()).unwrap();
    assert!(!step.terminated);
    assert!((wrap_angle(sim.pose().heading - heading).to_degrees() - 18.0).abs() < 0.5);
    assert_eq!(robot.odometry().angle_deg, 18);
}

#[test]
fn a_lifted_robot_reports_a_wheel_drop() {
    let (sim, mut robot) = robot_at(Pose::new(0.5, 0.66, 0.0));
    robot.reset(None).unwrap();
    sim.set_lifted(true);
    let err = robot.step(Action::Forward.id()).unwrap_err();
    assert!(matches!(CreateError::of(&err), Some(CreateError::WheelDrop(_))), "{err}");
}

#[test]
fn invalid_actions_and_parameters_are_errors() {
    let (sim, mut robot) = robot_at(Pose::new(0.5, 0.66, 0.0));
    assert!(matches!(robot.step(0), Err(EnvError::NeedsReset)));
    robot.reset(None).unwrap();
    assert!(matches!(robot.step(3), Err(EnvError::InvalidAction { action: 3, n_actions: 3 })));
    let bad = CreateParams::default().speed(900);
    assert!(Create::with_clock(sim.port(), sim.camera(), sim.clock(), bad).is_err());
}

#[test]
fn runs_in_another_thread_behind_box_dyn_env() {
    // The same robot, driven through `Box<dyn Env>` (what a user's experiment holds).
    let sim = Loopback::new(Pose::new(0.4, 0.66, std::f64::consts::PI)).unwrap();
    let handle = std::thread::spawn({
        let sim = sim.clone();
        move || {
            let mut env: Box<dyn Env> =
                Box::new(Create::with_clock(sim.port(), sim.camera(), sim.clock(), CreateParams::default()).unwrap());
            env.reset(None).unwrap();
            (0..5).map(|_| env.step(Action::Forward.id()).unwrap()).take_while(|s| !s.terminated).count()
        }
    });
    // 40 cm - 16.5 cm = 23.5 cm of room: three moves, the fourth bumps.
    assert_eq!(handle.join().unwrap(), 3);
}
