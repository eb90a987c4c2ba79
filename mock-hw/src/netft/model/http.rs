//! The box's web server: the two XML pages and the settings CGI pages. Requests are read and pages
//! written by `adapters::netft::{http, config}`; this file only applies a write to the stored
//! settings (with the ranges that depend on this box: its internal rate, its configuration slots and
//! calibrations) and fills the pages from the box's state.

use std::time::Duration;

use adapters::netft::config::{Netftapi2Page, NetftcalapiPage};
use adapters::netft::http::{
    CgiRequest, CommParam, ConfigParam, MonconParam, Request, RequestError, SettingParam,
};
use adapters::netft::wire::{AngleUnit, DistanceUnit, ForceUnit, Status, TorqueUnit};

use super::NetFtBox;
use crate::netft::settings::{CONFIG_SLOTS, Calibration, rounded_rate_hz};
use crate::netft::source::ForceSource;

/// Longest configuration name the box stores (`cfgnam`), in characters.
const CONFIG_NAME_MAX: usize = 32;

/// An HTTP reply of the model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpReply {
    /// Status code (200, 302, 400, 404).
    pub status: u16,
    /// Content type.
    pub content_type: &'static str,
    /// `Location` header for 302.
    pub location: Option<String>,
    /// Body (the page; for 400 and 404 the reason).
    pub body: String,
}

impl HttpReply {
    fn xml(body: String) -> Self {
        Self {
            status: 200,
            content_type: "text/xml",
            location: None,
            body,
        }
    }
    fn found(location: &str) -> Self {
        Self {
            status: 302,
            content_type: "text/html",
            location: Some(location.into()),
            body: String::new(),
        }
    }
    fn error(status: u16, msg: &str) -> Self {
        Self {
            status,
            content_type: "text/plain",
            location: None,
            body: msg.into(),
        }
    }
}

/// A value outside what this box accepts.
fn out_of_range(page: &'static str, key: &str, value: u32, expected: String) -> RequestError {
    RequestError::InvalidValue {
        page,
        key: key.to_owned(),
        value: value.to_string(),
        expected,
    }
}

impl<S: ForceSource> NetFtBox<S> {
    /// Handles `GET <target>` (path and query) on the box's web server: `200` with a page, `302`
    /// after a settings write, `400` naming the bad key or value (nothing changes), `404`.
    pub fn handle_http_get(&mut self, now: Duration, target: &str) -> HttpReply {
        self.advance(now);
        let request = match Request::decode(target) {
            Ok(r) => r,
            Err(e @ RequestError::NotFound { .. }) => return HttpReply::error(404, &e.to_string()),
            Err(e) => return HttpReply::error(400, &e.to_string()),
        };
        match request {
            Request::Netftapi2 { index } => {
                let idx = match index {
                    None => self.settings.active_config,
                    Some(i) if (i as usize) < CONFIG_SLOTS => i,
                    Some(i) => {
                        let expected = format!("a configuration slot of 0..={}", CONFIG_SLOTS - 1);
                        let e = out_of_range("netftapi2.xml", "index", i, expected);
                        return HttpReply::error(400, &e.to_string());
                    }
                };
                HttpReply::xml(self.netftapi2_page(now, idx).to_xml())
            }
            Request::Netftcalapi { index } => {
                let idx = match index {
                    None => {
                        let a = usize::try_from(self.settings.active_config).unwrap_or(0);
                        self.settings.configs.get(a).map_or(0, |c| c.calibration)
                    }
                    Some(i) if (i as usize) < self.opts.calibrations.len() => i,
                    Some(i) => {
                        let expected = format!(
                            "one of this box's {} calibrations",
                            self.opts.calibrations.len()
                        );
                        let e = out_of_range("netftcalapi.xml", "index", i, expected);
                        return HttpReply::error(400, &e.to_string());
                    }
                };
                HttpReply::xml(self.netftcalapi_page(idx).to_xml())
            }
            Request::Cgi(cgi) => {
                let location = cgi.page().location();
                match self.apply_cgi(cgi) {
                    Ok(()) => HttpReply::found(location),
                    Err(e) => HttpReply::error(400, &e.to_string()),
                }
            }
        }
    }

    /// Applies a settings write whole, or not at all.
    fn apply_cgi(&mut self, cgi: CgiRequest) -> Result<(), RequestError> {
        let mut s = self.settings.clone();
        match cgi {
            CgiRequest::Comm(params) => {
                let internal = self.opts.internal_rate_hz;
                for p in params {
                    match p {
                        CommParam::RdtRateHz(r) if r <= internal => {
                            s.rdt_rate_hz = rounded_rate_hz(internal, r).0;
                        }
                        CommParam::RdtRateHz(r) => {
                            let expected = format!("a rate of 1..={internal} Hz");
                            return Err(out_of_range("comm.cgi", "comrdtrate", r, expected));
                        }
                        CommParam::RdtBufferSize(b) => s.rdt_buffer_size = b,
                        CommParam::RdtEnabled(e) => s.rdt_enabled = e,
                        CommParam::MultiUnitSync(_) | CommParam::EtherNetIp(_) => {}
                    }
                }
                self.settings = s;
                if !self.settings.rdt_enabled {
                    // RDT switched off: the stream ends and start requests are ignored.
                    self.stream = None;
                }
            }
            CgiRequest::Setting(params) => {
                for p in params {
                    match p {
                        SettingParam::UserFilter(f) => s.user_filter = f,
                        SettingParam::ActiveConfig(c) if (c as usize) < CONFIG_SLOTS => {
                            s.active_config = c;
                        }
                        SettingParam::ActiveConfig(c) => {
                            let expected =
                                format!("a configuration slot of 0..={}", CONFIG_SLOTS - 1);
                            return Err(out_of_range("setting.cgi", "setcfgsel", c, expected));
                        }
                        SettingParam::Bias { axis, counts } => {
                            if let Some(slot) = s.bias_counts.get_mut(usize::from(axis)) {
                                *slot = counts;
                            } else {
                                return Err(RequestError::UnknownKey {
                                    page: "setting.cgi",
                                    key: format!("setbias{axis}"),
                                });
                            }
                        }
                        SettingParam::PeakEnable(_) => {}
                    }
                }
                self.settings = s;
            }
            CgiRequest::Config { slot, params } => {
                let ncal = self.opts.calibrations.len();
                let Some(cfg) = s
                    .configs
                    .get_mut(slot as usize)
                    .filter(|_| (slot as usize) < CONFIG_SLOTS)
                else {
                    let expected = format!("a configuration slot of 0..={}", CONFIG_SLOTS - 1);
                    return Err(out_of_range("config.cgi", "cfgid", slot, expected));
                };
                for p in params {
                    match p {
                        ConfigParam::Name(n) => {
                            cfg.name = n.chars().take(CONFIG_NAME_MAX).collect()
                        }
                        ConfigParam::Calibration(c) if (c as usize) < ncal => cfg.calibration = c,
                        ConfigParam::Calibration(c) => {
                            let expected = format!("one of this box's {ncal} calibrations");
                            return Err(out_of_range("config.cgi", "cfgcalsel", c, expected));
                        }
                        ConfigParam::ForceUnit(u) => cfg.scaling.force_unit = u,
                        ConfigParam::TorqueUnit(u) => cfg.scaling.torque_unit = u,
                        ConfigParam::Transform { axis, value } => {
                            if let Some(t) = cfg.transform.get_mut(usize::from(axis)) {
                                *t = value;
                            } else {
                                return Err(RequestError::UnknownKey {
                                    page: "config.cgi",
                                    key: format!("cfgtfx{axis}"),
                                });
                            }
                        }
                        ConfigParam::DistanceUnit(_) | ConfigParam::AngleUnit(_) => {}
                    }
                }
                self.settings = s;
            }
            CgiRequest::Moncon(params) => {
                for p in params {
                    match p {
                        MonconParam::Enable(m) => s.mc_enable = m,
                    }
                }
                self.settings = s;
            }
        }
        Ok(())
    }

    /// The `netftapi2.xml` page of configuration slot `idx` (status and reading measured at `now`).
    fn netftapi2_page(&mut self, now: Duration, idx: u32) -> Netftapi2Page {
        let (counts, status, _) = self.measure(now, false);
        let status = Status(status.0 | self.forced_status(now));
        let slot = self
            .settings
            .configs
            .get(idx as usize)
            .cloned()
            .unwrap_or_default();
        let cal = self
            .opts
            .calibrations
            .get(slot.calibration as usize)
            .cloned()
            .unwrap_or_else(Calibration::nano17_si_12_0_12);
        let sc = slot.scaling;
        let mut max_rating = [0.0; 6];
        for (i, (m, r)) in max_rating.iter_mut().zip(cal.range_si).enumerate() {
            *m = if i < 3 {
                r / sc.force_unit.to_newton()
            } else {
                r / sc.torque_unit.to_newton_metre()
            };
        }
        let s = &self.settings;
        Netftapi2Page {
            runstat: status,
            internal_rate_hz: self.opts.internal_rate_hz,
            counts,
            active_config: s.active_config,
            user_filter: s.user_filter,
            bias_counts: s.bias_counts,
            mc_enable: s.mc_enable,
            config_name: slot.name,
            calibration: slot.calibration,
            calibration_serial: cal.serial,
            scaling: sc,
            transform: slot.transform,
            transform_distance_unit: DistanceUnit::Millimetre,
            transform_angle_unit: AngleUnit::Degrees,
            max_rating,
            rdt_enabled: s.rdt_enabled,
            rdt_rate_hz: s.rdt_rate_hz,
            rdt_buffer_size: s.rdt_buffer_size,
            net_ip: "127.0.0.1".into(),
            hw_addr: "00:16:BD:00:00:17".into(),
            board_serial: "3240".into(),
            board_version: "palpate-mock".into(),
            product_name: "Net F/T (palpate mock)".into(),
        }
    }

    /// The `netftcalapi.xml` page of calibration `idx`, in the calibration's units (N, N-mm).
    fn netftcalapi_page(&self, idx: u32) -> NetftcalapiPage {
        let cal = self
            .opts
            .calibrations
            .get(idx as usize)
            .cloned()
            .unwrap_or_else(Calibration::nano17_si_12_0_12);
        let mut max_rating = cal.range_si;
        for torque_n_mm in max_rating.iter_mut().skip(3) {
            *torque_n_mm *= 1000.0;
        }
        NetftcalapiPage {
            serial: cal.serial,
            part: cal.part,
            counts_per_force: cal.calcpf,
            counts_per_torque: cal.calcpt,
            force_unit: ForceUnit::N,
            torque_unit: TorqueUnit::Nmm,
            date: cal.date,
            max_rating,
        }
    }
}
