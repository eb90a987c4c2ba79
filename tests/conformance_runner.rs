//! Conformance of both devices through the product's own IO path: `palpate::rt::runner::CellConnection`
//! (what `palpate run`, `palpate check` and `palpate experiment --config` connect with) discovers
//! the box's configuration, opens the RDT socket and the robot streams, and probes both devices
//! through the host without moving anything.
//!
//! By default the in-process emulators on 127.0.0.1 port 0; `PALPATE_NETFT_ADDR` and
//! `PALPATE_FANUC_ADDR` name real devices instead (see `tests/conformance/mod.rs`). Nothing here
//! moves the robot, so no `PALPATE_CONFORMANCE_ARM` is needed.

mod conformance;

use std::time::Duration;

use conformance::{EMULATED_RATE_HZ, EMULATED_WRENCH, FanucUnderTest, NetFtUnderTest, bounded};
use mock_hw::robot::RobotConfig;
use palpate::host::trace::NullSink;
use palpate::rt::cellconfig::CellConfig;
use palpate::rt::runner::CellConnection;

fn cell_for(netft: &NetFtUnderTest, robot: &FanucUnderTest) -> CellConfig {
    let mut cell = CellConfig::default();
    cell.fanuc.motion = robot.motion;
    cell.fanuc.state = robot.state;
    cell.netft.box_ip = netft.addrs.ip;
    cell.netft.rdt_port = netft.addrs.rdt_port;
    cell.netft.tcp_port = netft.addrs.tcp_port;
    cell.netft.http_port = netft.addrs.http_port;
    cell
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_runners_connection_streams_the_sensor_and_reads_the_robot() {
    bounded("runner connection", async {
        let netft = NetFtUnderTest::open().await;
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        let cell = cell_for(&netft, &robot);
        let mut conn =
            tokio::time::timeout(Duration::from_secs(20), CellConnection::connect(&cell))
                .await
                .expect("connect within 20 s")
                .unwrap_or_else(|e| panic!("connect through the runner's path: {e}"));
        let report = tokio::time::timeout(
            Duration::from_secs(20),
            conn.probe(&mut NullSink, Duration::from_secs(3)),
        )
        .await
        .expect("probe within 20 s");
        assert!(report.samples > 0, "force samples arrived: {report:?}");
        assert!(
            report.robot_pose.is_some(),
            "the robot's CART_STATE arrived: {report:?}"
        );
        assert!(report.robot_status.is_some(), "the robot's STATUS arrived");
        assert!(report.fanuc_latched.is_none(), "{:?}", report.fanuc_latched);
        if netft.is_emulator() {
            // The emulated box's constant wrench, within the calibration's count resolution.
            let w = report.latest_wrench.expect("a sample");
            for (got, want) in w.iter().zip(EMULATED_WRENCH) {
                assert!(
                    (got - want).abs() < 1e-2,
                    "wrench {w:?}, expected {EMULATED_WRENCH:?}"
                );
            }
            // A probe collects for 250 ms after both devices answered: at 1 kHz, well over 100.
            assert!(
                report.samples > 100,
                "{} samples at {EMULATED_RATE_HZ} Hz",
                report.samples
            );
        }
        let _ = conn.close(&mut NullSink).await;
        robot.close().await;
        netft.close().await;
    })
    .await;
}
