//! The TCP 49151 command interface: READFT, READCALINFO, WRITETRANSFORM, WRITETHRESHOLD.

use std::time::Duration;

use adapters::netft::wire::{
    self, CalInfo, ReadFtReply, Status, TcpCommand, WireError, WriteReply,
};

use super::NetFtBox;
use crate::netft::settings::Threshold;
use crate::netft::source::ForceSource;

impl<S: ForceSource> NetFtBox<S> {
    /// Handles one 20-byte TCP command and returns the reply bytes.
    pub fn handle_tcp_command(
        &mut self,
        now: Duration,
        bytes: &[u8],
    ) -> Result<Vec<u8>, WireError> {
        self.advance(now);
        let cmd = TcpCommand::decode(bytes)?;
        let cal = self.calibration();
        Ok(match cmd {
            TcpCommand::ReadFt {
                mc_enable,
                sys_commands,
            } => {
                self.settings.mc_enable = mc_enable;
                if sys_commands & wire::SYS_CLEAR_LATCH != 0 {
                    self.latched = false;
                }
                if sys_commands & wire::SYS_BIAS != 0 {
                    self.settings.bias_counts = [0; 6];
                    let (raw, _, _) = self.measure(now, false);
                    self.settings.bias_counts = raw;
                }
                let (counts, status, _) = self.measure(now, true);
                let mut counts16 = [0i16; 6];
                for ((o, c), sf) in counts16.iter_mut().zip(counts).zip(cal.scale_factors) {
                    let v = i64::from(c) / i64::from(sf.max(1));
                    *o = v.clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i16;
                }
                let status = Status(status.0 | self.forced_status(now));
                ReadFtReply {
                    status_hi: (status.0 >> 16) as u16,
                    counts16,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::ReadCalInfo => {
                let s = self.scaling();
                CalInfo {
                    force_unit: s.force_unit,
                    torque_unit: s.torque_unit,
                    counts_per_force: s.counts_per_force,
                    counts_per_torque: s.counts_per_torque,
                    scale_factors: cal.scale_factors,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::WriteTransform {
                dist_units,
                angle_units,
                transform_x100,
            } => {
                self.settings.tcp_transform =
                    Some((dist_units.code(), angle_units.code(), transform_x100));
                WriteReply {
                    command: 2,
                    status: 0,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::WriteThreshold {
                index,
                axis,
                output_code,
                comparison,
                compare_value,
            } => {
                let ok = match self.settings.thresholds.get_mut(usize::from(index)) {
                    Some(slot) => {
                        *slot = Some(Threshold {
                            axis,
                            comparison,
                            compare_value,
                            output_code,
                        });
                        true
                    }
                    None => false,
                };
                WriteReply {
                    command: 3,
                    status: u8::from(!ok),
                }
                .encode()
                .to_vec()
            }
        })
    }
}
