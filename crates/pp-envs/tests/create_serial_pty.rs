//! `Create` over the `serial` feature's transport on a real terminal device: a
//! pseudo-terminal pair, the simulated robot ([`Loopback`]) answering on the master end in a
//! thread, and [`serial::open`] on the slave end's path, on the real clock. The same cases as
//! the in-memory tests (`create_hardware.rs`): an episode that ends at a wall, and silent,
//! short, corrupt and late replies, each a typed error, never a hang.
//!
//! The robot's simulated clock follows the wall clock here, so motion takes real time (a few
//! seconds for the whole file). Nothing is asserted about durations; a watchdog fails the test
//! binary if a test hangs.
#![cfg(all(feature = "serial", unix))]
use pp_envs::create::loopback::{Fault, Loopback, LoopbackCamera};
use pp_envs::create::{
    Action, Clock, Create, CreateError, CreateParams, Pose, ROBOT_RADIUS, Recover, serial, wrap_angle,
};
use pp_envs::{Env, EnvError};
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const SIZE: f64 = 1.32;

/// Exits the test binary with a message if it is not dropped within `limit`: a hang fails the
/// run instead of stalling it. Every step gives up within a second, so the limit is generous.
struct Watchdog(#[allow(dead_code)] mpsc::Sender<()>);

fn watchdog(test: &'static str) -> Watchdog {
    let (tx, rx) = mpsc::channel::<()>();
    std::thread::spawn(move || {
        if rx.recv_timeout(Duration::from_secs(120)) == Err(RecvTimeoutError::Timeout) {
            eprintln!("{test}: no result after 120 s, the serial path hangs");
            std::process::exit(101);
        }
    });
    Watchdog(tx)
}

/// Opens a pseudo-terminal pair: the master end (non-blocking) and the slave's device path.
/// The slave's own descriptor is returned too; close it once the port is open.
fn openpty() -> (File, OwnedFd, String) {
    let (mut master, mut slave) = (-1, -1);
    // SAFETY: `openpty` writes two descriptors into the given integers; the name, terminal
    // settings and window size pointers may be null.
    let rc =
        unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
    assert_eq!(rc, 0, "openpty failed: {}", std::io::Error::last_os_error());
    // SAFETY: both descriptors were just opened and are owned by nothing else.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    let mut name = [0u8; 256];
    // SAFETY: the buffer is valid for its whole length, which is passed.
    let rc = unsafe { libc::ttyname_r(slave.as_raw_fd(), name.as_mut_ptr().cast(), name.len()) };
    assert_eq!(rc, 0, "ttyname_r failed: {}", std::io::Error::from_raw_os_error(rc));
    let len = name.iter().position(|&b| b == 0).unwrap_or(name.len());
    let path = String::from_utf8(name[..len].to_vec()).unwrap();
    // SAFETY: `fcntl` on a descriptor we own; O_NONBLOCK makes reads on the master return
    // `WouldBlock` instead of waiting.
    unsafe {
        let flags = libc::fcntl(master.as_raw_fd(), libc::F_GETFL);
        assert!(flags >= 0 && libc::fcntl(master.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK) == 0);
    }
    (File::from(master), slave, path)
}

/// The simulated robot behind the master end: bytes from the terminal go to the robot, its
/// replies go back when they are due, and its clock keeps up with the wall clock.
struct PtyRobot {
    sim: Loopback,
    stop: Arc<AtomicBool>,
    relay: Option<JoinHandle<()>>,
}

impl PtyRobot {
    fn relay(sim: Loopback, mut master: File, stop: Arc<AtomicBool>) {
        let mut port = sim.port();
        port.set_read_timeout(Duration::ZERO); // only replies that are due now
        let clock = sim.clock();
        let start = Instant::now();
        let mut buf = [0u8; 256];
        while !stop.load(Ordering::SeqCst) {
            let (real, now) = (start.elapsed(), clock.now());
            if real > now {
                clock.advance(real - now);
            }
            let mut idle = true;
            match master.read(&mut buf) {
                Ok(n) if n > 0 => {
                    port.write_all(&buf[..n]).unwrap();
                    idle = false;
                }
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {}
                // EIO: no slave end is open (yet, or any more).
                Err(_) => {}
            }
            loop {
                match port.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        master.write_all(&buf[..n]).unwrap();
                        idle = false;
                    }
                    _ => break,
                }
            }
            if idle {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
    }

    /// A robot at `pose` on a fresh terminal pair, and a `Create` on the slave's path.
    fn start(pose: Pose) -> (Self, Create<impl Read + Write, LoopbackCamera>) {
        let sim = Loopback::new(pose).unwrap();
        let (master, slave, path) = openpty();
        let stop = Arc::new(AtomicBool::new(false));
        let relay = std::thread::spawn({
            let (sim, stop) = (sim.clone(), stop.clone());
            move || Self::relay(sim, master, stop)
        });
        let port = serial::open(&path, Duration::from_millis(5)).unwrap();
        drop(slave);
        let create = Create::new(port, sim.camera(), params()).unwrap();
        (Self { sim, stop, relay: Some(relay) }, create)
    }
}

impl Drop for PtyRobot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(relay) = self.relay.take() {
            let _ = relay.join();
        }
    }
}

/// The parameters of every test: replies may take half a second (a loaded machine must not
/// turn a prompt reply into a timeout).
fn params() -> CreateParams {
    CreateParams::default().reply_timeout(Duration::from_millis(500))
}

#[test]
fn an_episode_over_a_terminal_drives_to_the_wall_and_the_bump_ends_it() {
    let _dog = watchdog("episode");
    let (robot, mut create) = PtyRobot::start(Pose::new(SIZE - ROBOT_RADIUS - 0.30, 0.66, 0.0));
    assert_eq!(create.reset(None).unwrap().len(), 1200);
    let mut rewards = Vec::new();
    loop {
        let step = create.step(Action::Forward.id()).unwrap();
        rewards.push(step.reward);
        if step.terminated {
            break;
        }
        // Odometry comes back over the terminal: about 7.5 cm per move.
        assert!((i32::from(create.odometry().distance_mm) - 75).abs() <= 15, "{:?}", create.odometry());
        assert!(rewards.len() < 10, "never bumped: {:?}", robot.sim.pose());
    }
    // 30 cm of room: about four moves, then the bump.
    assert!((3..=5).contains(&rewards.len()), "{rewards:?}");
    assert_eq!(rewards.last(), Some(&0.0));
    let end = robot.sim.pose();
    assert!((end.x - (SIZE - ROBOT_RADIUS)).abs() < 0.01, "{end:?}");
    assert!(matches!(create.step(0), Err(EnvError::NeedsReset)));

    // Turning about lets it go on; then a turn, whose odometry (read over the terminal) agrees
    // with the simulated heading.
    create.recover().unwrap();
    let about = wrap_angle(robot.sim.pose().heading).abs().to_degrees();
    assert!((about - 180.0).abs() < 10.0, "{about}");
    let before = robot.sim.pose().heading;
    let step = create.step(Action::Left.id()).unwrap();
    assert!(!step.terminated);
    let turned = wrap_angle(robot.sim.pose().heading - before).to_degrees();
    assert!((turned - 18.0).abs() < 5.0, "{turned}");
    assert!((f64::from(create.odometry().angle_deg) - turned).abs() <= 1.0, "{:?} vs {turned}", create.odometry());
}

fn fault_error(fault: Fault, action: Action) -> (PtyRobot, Create<impl Read + Write, LoopbackCamera>, EnvError) {
    let (robot, mut create) = PtyRobot::start(Pose::new(0.5, 0.66, 0.0));
    create.reset(None).unwrap();
    robot.sim.set_fault(fault);
    let err = create.step(action.id()).unwrap_err();
    (robot, create, err)
}

#[test]
fn a_silent_robot_times_out() {
    let _dog = watchdog("silent");
    let (_robot, mut create, err) = fault_error(Fault::Silent, Action::Left);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Timeout { expected: 5, .. })), "{err}");
    assert!(matches!(&err, EnvError::Io(e) if e.kind() == ErrorKind::TimedOut));
    assert!(matches!(create.step(0), Err(EnvError::NeedsReset)));
}

#[test]
fn a_short_reply_is_reported_as_such() {
    let _dog = watchdog("short");
    let (_robot, _create, err) = fault_error(Fault::Short, Action::Right);
    assert!(matches!(CreateError::of(&err), Some(CreateError::ShortReply { expected: 5, got: 4, .. })), "{err}");
}

#[test]
fn a_corrupt_reply_is_reported_as_such() {
    let _dog = watchdog("corrupt");
    let (_robot, _create, err) = fault_error(Fault::Corrupt, Action::Forward);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Corrupt(_))), "{err}");
    assert!(matches!(&err, EnvError::Io(e) if e.kind() == ErrorKind::InvalidData));
}

#[test]
fn a_late_reply_times_out_and_reset_discards_it() {
    let _dog = watchdog("late");
    let (robot, mut create, err) = fault_error(Fault::Late(Duration::from_millis(1500)), Action::Left);
    assert!(matches!(CreateError::of(&err), Some(CreateError::Timeout { .. })), "{err}");
    // Wait until the late reply has arrived; reset must not take it for the next reply.
    robot.sim.set_fault(Fault::None);
    std::thread::sleep(Duration::from_millis(1500));
    create.reset(None).unwrap();
    let heading = robot.sim.pose().heading;
    let step = create.step(Action::Left.id()).unwrap();
    assert!(!step.terminated);
    let turned = wrap_angle(robot.sim.pose().heading - heading).to_degrees();
    assert!((f64::from(create.odometry().angle_deg) - turned).abs() <= 1.0, "{:?} vs {turned}", create.odometry());
}

#[test]
fn a_missing_device_is_a_typed_error() {
    let e = serial::open("/dev/pp-envs-no-such-port", Duration::from_millis(5)).err().unwrap();
    assert!(
        matches!(&e, EnvError::Device(m) if m.contains("cannot open serial port /dev/pp-envs-no-such-port")),
        "{e}"
    );
}
