//! Conformance of both devices through their one driver each (`adapters::netft::driver`,
//! `adapters::fanuc::driver`), the loop the runner, `palpate netft`, `palpate robot`,
//! `NetFtStream` and `FanucClient` all turn: open; a tare and a stop on the box; an armed small
//! move and a stop halfway on the robot.
//!
//! By default the in-process emulators on 127.0.0.1 port 0; `PALPATE_NETFT_ADDR` and
//! `PALPATE_FANUC_ADDR` name real devices instead (see `tests/conformance/mod.rs`). The robot
//! moves only on the emulator or with `PALPATE_CONFORMANCE_ARM=1`, inside the tests' safe
//! envelope (1.5 mm up from where it stands, at 1 mm/s).

mod conformance;

use std::time::Duration;

use adapters::fanuc::driver::{FanucDriver, RobotAddress};
use adapters::fanuc::link::{Event as FanucEvent, Fault, Link as FanucLink, MoveError};
use adapters::fanuc::wire::{CartState, Pose, Termination};
use adapters::netft::driver::{NetftDriver, Wake};
use adapters::netft::link::{Event as NetftEvent, Link as NetftLink, Order};
use conformance::{
    EMULATED_WRENCH, FanucUnderTest, NetFtUnderTest, STOP_MOVE_MM, STOP_SPEED_MM_S, WAIT, bounded,
    offset, safe_link,
};
use mock_hw::robot::RobotConfig;
use tokio::time::Instant;

/// Turns the box's driver until `pred` accepts an event of the link (bounded by [`WAIT`]).
async fn netft_until(
    driver: &mut NetftDriver,
    link: &mut NetftLink,
    what: &str,
    mut pred: impl FnMut(&NetftEvent) -> bool,
) -> NetftEvent {
    let until = driver.now() + WAIT;
    loop {
        while let Some(event) = link.poll_event() {
            if pred(&event) {
                return event;
            }
        }
        assert!(driver.now() < until, "no {what} within {WAIT:?}");
        let wake = driver
            .wait(link, Some(until), std::future::pending::<()>())
            .await;
        assert_ne!(wake, Wake::Other(()));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_box_driver_streams_tares_and_stops() {
    bounded("netft driver", async {
        let dev = NetFtUnderTest::open().await;
        let config = dev.transport();
        let mut driver = NetftDriver::open(&config, Instant::now())
            .await
            .unwrap_or_else(|e| panic!("open the box at {}: {e}", dev.rdt_addr()));
        let mut link = driver.link(config.link.clone());
        link.start(driver.now());
        let first = netft_until(
            &mut driver,
            &mut link,
            "sample",
            |e| matches!(e, NetftEvent::Sample(s) if s.order == Order::InOrder),
        )
        .await;
        let NetftEvent::Sample(first) = first else {
            unreachable!("the predicate accepts samples only")
        };
        if dev.is_emulator() {
            for (got, want) in first.wrench.iter().zip(EMULATED_WRENCH) {
                assert!((got - want).abs() < 1e-2, "{:?}", first.wrench);
            }
        }
        // A host tare over 100 ms: the mean is the bias, and later samples read it off.
        link.tare(driver.now(), Duration::from_millis(100));
        let done = netft_until(&mut driver, &mut link, "tare result", |e| {
            matches!(e, NetftEvent::TareDone { .. })
        })
        .await;
        let NetftEvent::TareDone { bias, samples } = done else {
            unreachable!("the predicate accepts tare results only")
        };
        assert!(samples > 0, "the tare averaged samples");
        let after = netft_until(
            &mut driver,
            &mut link,
            "sample after the tare",
            |e| matches!(e, NetftEvent::Sample(s) if s.order == Order::InOrder),
        )
        .await;
        let NetftEvent::Sample(after) = after else {
            unreachable!("the predicate accepts samples only")
        };
        if dev.is_emulator() {
            for ((b, want), zeroed) in bias.iter().zip(EMULATED_WRENCH).zip(after.wrench) {
                assert!((b - want).abs() < 1e-2, "bias {bias:?}");
                assert!(zeroed.abs() < 1e-2, "tared reading {:?}", after.wrench);
            }
        }
        // Stop: the request goes out and the box stops streaming to this socket.
        link.stop(driver.now());
        assert_eq!(driver.flush(&mut link).await, 1, "one stop request");
        let before = driver.socket_counters().datagrams;
        // Datagrams already in flight may land; then nothing more within a window meant to
        // elapse.
        let quiet_from = driver.now() + Duration::from_millis(100);
        let quiet_until = quiet_from + Duration::from_millis(300);
        let mut at_quiet = None;
        while driver.now() < quiet_until {
            driver
                .wait(&mut link, Some(quiet_until), std::future::pending::<()>())
                .await;
            if at_quiet.is_none() && driver.now() >= quiet_from {
                at_quiet = Some(driver.socket_counters().datagrams);
            }
        }
        let at_quiet = at_quiet.unwrap_or(before);
        assert_eq!(
            driver.socket_counters().datagrams,
            at_quiet,
            "the box kept streaming after the stop request"
        );
        dev.close().await;
    })
    .await;
}

/// Turns the robot's driver until `pred` accepts an event of the link (bounded by [`WAIT`]);
/// returns it with the events before it.
async fn robot_until(
    driver: &mut FanucDriver,
    link: &mut FanucLink,
    what: &str,
    mut pred: impl FnMut(&FanucEvent) -> bool,
) -> (FanucEvent, Vec<FanucEvent>) {
    let until = driver.now() + WAIT;
    let mut before = Vec::new();
    loop {
        while let Some(event) = link.poll_event() {
            if pred(&event) {
                return (event, before);
            }
            before.push(event);
        }
        assert!(
            driver.now() < until,
            "no {what} within {WAIT:?}; events {before:?}"
        );
        driver
            .wait(link, Some(until), std::future::pending::<()>())
            .await;
    }
}

/// Turns the robot's driver until a CART_STATE satisfies `pred` (bounded by [`WAIT`]).
async fn robot_state(
    driver: &mut FanucDriver,
    link: &mut FanucLink,
    mut pred: impl FnMut(&CartState) -> bool,
) -> CartState {
    let until = driver.now() + WAIT;
    loop {
        if let Some((_, st)) = link.latest_state()
            && pred(&st)
        {
            return st;
        }
        assert!(
            driver.now() < until,
            "no such CART_STATE within {WAIT:?}; last {:?}",
            link.latest_state()
        );
        driver
            .wait(link, Some(until), std::future::pending::<()>())
            .await;
    }
}

/// Sends a FINE move at the stop test's speed through the link's envelope, turning the driver
/// while the STATUS is a few ms too old for it (bounded by [`WAIT`]).
async fn send_move(driver: &mut FanucDriver, link: &mut FanucLink, target: Pose) -> i32 {
    let until = driver.now() + WAIT;
    loop {
        match link.send_move(driver.now(), target, STOP_SPEED_MM_S, Termination::Fine) {
            Ok(seq) => return seq,
            Err(MoveError::StatusStale { .. }) if driver.now() < until => {
                let soon = driver.now() + Duration::from_millis(20);
                driver
                    .wait(link, Some(soon), std::future::pending::<()>())
                    .await;
            }
            Err(e) => panic!("move to {target:?}: {e}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_driver_arms_moves_and_stops() {
    bounded("fanuc driver", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        if !robot.may_move("fanuc driver") {
            robot.close().await;
            return;
        }
        let start = robot.current_pose().await;
        let address = RobotAddress::Tcp {
            motion: robot.motion,
            state: robot.state,
            timeout: WAIT,
        };
        let mut driver = FanucDriver::open(&address, Instant::now())
            .await
            .unwrap_or_else(|e| panic!("open the robot at {address}: {e}"));
        let mut link = FanucLink::new(safe_link(&start), driver.now());
        link.arm(driver.now()).expect("arming starts");
        let (armed, _) = robot_until(&mut driver, &mut link, "Armed", |e| {
            matches!(e, FanucEvent::Armed | FanucEvent::ArmRefused { .. })
        })
        .await;
        assert_eq!(armed, FanucEvent::Armed, "the robot refused RESET");
        robot_state(&mut driver, &mut link, |_| true).await;
        // A small move up, sent through the link's envelope; retry while the STATUS is a few ms
        // too old for it.
        let target = offset(&start, 0.0, 0.0, STOP_MOVE_MM);
        let seq = send_move(&mut driver, &mut link, target).await;
        let moving = robot_state(&mut driver, &mut link, |st| {
            st.in_motion && f64::from(st.pose.z_mm - start.z_mm) >= 0.1
        })
        .await;
        link.stop(driver.now());
        let (latched, before) = robot_until(&mut driver, &mut link, "the stop latch", |e| {
            matches!(e, FanucEvent::Latched(_))
        })
        .await;
        assert_eq!(latched, FanucEvent::Latched(Fault::StopRequested));
        assert!(
            !before
                .iter()
                .any(|e| matches!(e, FanucEvent::MoveDone { seq: s, .. } if *s == seq)),
            "the move completed before the stop: {before:?}"
        );
        let halted = robot_state(&mut driver, &mut link, |st| !st.in_motion).await;
        let dz = f64::from(halted.pose.z_mm - start.z_mm);
        println!("stopped at {moving:?}; halted {dz:.3} mm above the start");
        assert!(
            dz <= f64::from(STOP_MOVE_MM) - 0.3,
            "halted {dz:.3} mm up: the move was not stopped midway"
        );
        assert!(
            matches!(
                link.send_move(driver.now(), start, STOP_SPEED_MM_S, Termination::Fine),
                Err(MoveError::Latched(Fault::StopRequested))
            ),
            "latched after the stop"
        );
        // Back down to the start, re-armed (a step of at most 1.5 mm, never below it).
        link.arm(driver.now()).expect("re-arming starts");
        robot_until(&mut driver, &mut link, "Armed", |e| {
            matches!(e, FanucEvent::Armed)
        })
        .await;
        let back = send_move(&mut driver, &mut link, start).await;
        robot_until(
            &mut driver,
            &mut link,
            "the move back",
            |e| matches!(e, FanucEvent::MoveDone { seq, .. } if *seq == back),
        )
        .await;
        driver.close(&mut link).await;
        robot.close().await;
    })
    .await;
}
