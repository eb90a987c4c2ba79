//! `palpate netft info`: the box's configuration, identity and calibration.

use super::*;

#[derive(Debug, Serialize)]
struct InfoJson<'a> {
    command: &'static str,
    box_ip: IpAddr,
    config: &'a adapters::netft::config::DeviceConfig,
    info: Option<&'a BoxInfo>,
    info_error: Option<String>,
    calinfo: Option<adapters::netft::wire::CalInfo>,
    calinfo_error: Option<String>,
    rcvbuf_requested_bytes: usize,
    rcvbuf_granted_bytes: usize,
    exit_code: i32,
}

pub(super) async fn info(args: &SensorArgs, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let bench = match open(&cell, "info").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let box_info = inspect::read_box_info(&cell.netft).await;
    let calinfo = inspect::read_calinfo(&cell.netft).await;
    let d = bench.config();
    if json {
        print_json(&InfoJson {
            command: "netft info",
            box_ip: cell.netft.box_ip,
            config: d,
            info: box_info.as_ref().ok(),
            info_error: box_info.as_ref().err().map(ToString::to_string),
            calinfo: calinfo.as_ref().ok().copied(),
            calinfo_error: calinfo.as_ref().err().map(ToString::to_string),
            rcvbuf_requested_bytes: cell.netft.rcvbuf_bytes,
            rcvbuf_granted_bytes: bench.driver.granted_rcvbuf_bytes(),
            exit_code: exit::OK,
        });
    } else {
        let n = &cell.netft;
        println!(
            "net f/t box {} (HTTP {}, TCP {}, RDT {}/udp)",
            n.box_ip, n.http_port, n.tcp_port, n.rdt_port
        );
        let row = |name: &str, value: String| println!("  {name:<17} {value}");
        let or_dash = |v: &Option<String>| v.clone().unwrap_or_else(|| "-".into());
        match &box_info {
            Ok(i) => {
                row("product", or_dash(&i.product));
                row("firmware", or_dash(&i.firmware));
                row("board serial", or_dash(&i.board_serial));
                row("MAC address", or_dash(&i.mac_address));
                row(
                    "calibration",
                    format!(
                        "serial {}, part {}, dated {}, slot {}",
                        or_dash(&i.calibration_serial),
                        or_dash(&i.calibration_part),
                        or_dash(&i.calibration_date),
                        i.calibration_slot
                            .map_or_else(|| "-".into(), |s| s.to_string())
                    ),
                );
                if let Some(mr) = &i.max_rating {
                    row(
                        "rated range",
                        format!(
                            "{} ({} Fx Fy Fz, {} Tx Ty Tz)",
                            mr.replace(';', " "),
                            d.scaling.force_unit.name(),
                            d.scaling.torque_unit.name()
                        ),
                    );
                }
            }
            Err(e) => row("web pages", format!("not read: {e}")),
        }
        row(
            "configuration",
            format!(
                "{}, slot {}, from {}",
                d.config_name
                    .as_deref()
                    .map_or_else(|| "unnamed".to_owned(), |n| format!("\"{n}\"")),
                d.active_config
                    .map_or_else(|| "-".into(), |s| s.to_string()),
                d.source
            ),
        );
        row(
            "units",
            format!(
                "force {}, torque {}",
                d.scaling.force_unit.name(),
                d.scaling.torque_unit.name()
            ),
        );
        row(
            "counts per unit",
            format!(
                "{} per {} (force), {} per {} (torque)",
                d.scaling.counts_per_force,
                d.scaling.force_unit.name(),
                d.scaling.counts_per_torque,
                d.scaling.torque_unit.name()
            ),
        );
        row(
            "RDT rate",
            format!(
                "{} Hz, {} record(s) per datagram{}",
                d.rdt_rate_hz,
                d.rdt_buffer_size,
                d.internal_rate_hz
                    .map_or_else(String::new, |r| format!(", internal rate {r} Hz"))
            ),
        );
        if let Some(f) = d.user_filter {
            row("low-pass filter", format!("setuserfilter {f}"));
        }
        if let Some(s) = d.runstat {
            row("box status", format!("{s} (runstat)"));
        }
        match &calinfo {
            Ok(c) => {
                let agrees = c.scaling() == d.scaling;
                row(
                    "READCALINFO",
                    format!(
                        "{} counts per {}, {} counts per {}: {}",
                        c.counts_per_force,
                        c.force_unit.name(),
                        c.counts_per_torque,
                        c.torque_unit.name(),
                        if agrees {
                            "agrees with the configuration"
                        } else {
                            "DIFFERS from the configuration in use"
                        }
                    ),
                );
            }
            Err(e) => row("READCALINFO", format!("not read: {e}")),
        }
        let granted = bench.driver.granted_rcvbuf_bytes();
        row(
            "SO_RCVBUF",
            format!(
                "{granted} bytes granted ({} requested{})",
                n.rcvbuf_bytes,
                if granted < n.rcvbuf_bytes {
                    "; raise net.core.rmem_max"
                } else {
                    ""
                }
            ),
        );
    }
    bench.close(&mut NullSink).await;
    exit::OK
}
